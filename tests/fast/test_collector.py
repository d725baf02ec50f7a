"""unified.fast.collector.LeanCollector against TorchRL's Collector: for the same seed, the same batches (every
key, dtype, device, value), the same open rollout (`_carrier`) and the same random stream afterwards, on every
env option unified has, with a real algorithm's collection policy; and the random phase in large batches learns
exactly what one batch at a time learns."""

from __future__ import annotations

import csv
import importlib

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector

from unified.config.schemas import compose_config  # not the suite's: these test the fast path whatever --fast says
from unified.fast import collector as lean
from unified.fast.collector import LeanCollector
from unified.loop import checkpoint as ckpt
from unified.loop.experiment import Experiment
from unified.loop.state import rng_states, set_rng_states

STEPS = 8  # steps per env in a batch
BATCHES = 4  # batches compared per case: two of random actions (off-policy algorithms), then two of the policy's

# name: (overrides, num_envs); episodes are cut short (env.max_steps) so that every case crosses episode ends
CASES = {
    "cartpole-dqn-1": (["env=cartpole", "algo=dqn"], 1),
    "cartpole-dqn-3": (["env=cartpole", "algo=dqn"], 3),
    "cartpole_seed-ppo-3": (["env=cartpole_seed", "algo=ppo", "env.max_steps=12"], 3),
    "cartpole-reinforce_lstm-3": (["env=cartpole", "algo=reinforce", "network=lstm"], 3),  # LSTM state primers
    "catch-dqn_cnn-2": (["env=catch", "algo=dqn", "network=cnn", "env.max_steps=12"], 2),  # CatFrames, uint8 frames
    "driving-ppo_cnn-2": (["env=driving", "algo=ppo", "network=cnn", "env.max_steps=12"], 2),
    "ballbalance-sac-1": (["env=ballbalance", "algo=sac", "env.max_steps=12"], 1),
    "ballbalance-sac-3": (["env=ballbalance", "algo=sac", "env.max_steps=12"], 3),
    "halfcheetah-sac-1": (["env=halfcheetah", "algo=sac", "env.max_steps=12"], 1),
    "halfcheetah-td3-3": (["env=halfcheetah", "algo=td3", "env.max_steps=12"], 3),
    "pendulum-ddpg-3": (["env=pendulum", "algo=ddpg", "env.max_steps=12"], 3),  # OU noise state primers (private keys)
    "pendulum-ppo-1": (["env=pendulum", "algo=ppo", "env.max_steps=12"], 1),
    "gym_cartpole-dqn-1": (["env=gym", "algo=dqn", "env.max_steps=20"], 1),  # gymnasium Discrete actions
    "gym_cartpole-ppo-3": (["env=gym", "algo=ppo"], 3),
    "dmc-sac-2": (["env=dmc", "env.domain=cartpole", "env.task=balance", "algo=sac", "env.max_steps=12"], 2),
    "robotics-sac-2": (["env=robotics", "algo=sac", "env.max_steps=12"], 2),
}


def overrides_of(name: str, random_batches: int = 2) -> list[str]:
    overrides, num_envs = CASES[name]
    off_policy = overrides[1] in ("algo=dqn", "algo=sac", "algo=td3", "algo=ddpg")
    random = [f"algo.learning_starts={random_batches * num_envs * STEPS}"] if off_policy else []
    return [*overrides, f"env.num_envs={num_envs}", f"algo.steps_per_batch={STEPS}", *random, "progress=none"]


def collect(overrides, run_dir, monkeypatch, use_lean: bool, batches: int, random_phase_frames: int = 0):
    """`batches` batches of the collector Experiment.make_collector builds (LeanCollector or TorchRL's); then its
    carrier and the torch random state."""
    with monkeypatch.context() as patch:
        patch.setattr(lean, "RANDOM_PHASE_FRAMES", random_phase_frames)
        if not use_lean:
            patch.setattr(LeanCollector, "takes", classmethod(lambda cls, env, policy=None: False))
        experiment = Experiment(compose_config(overrides), run_dir)
        collector = experiment.make_collector()
    assert isinstance(collector, LeanCollector) == use_lean
    iterator = iter(collector)
    out = [next(iterator) for _ in range(batches)]
    carrier, rng = collector._carrier.clone(), torch.get_rng_state()
    iterator.close()
    collector.shutdown()
    return out, carrier, rng


def assert_same_tensordict(ours, theirs, what: str) -> None:
    assert set(ours.keys(True, True)) == set(theirs.keys(True, True)), what
    assert ours.batch_size == theirs.batch_size and ours.device == theirs.device, what
    for key in theirs.keys(True, True):
        a, b = ours.get(key), theirs.get(key)
        assert (a.dtype, a.shape, a.device) == (b.dtype, b.shape, b.device), (what, key)
        assert torch.equal(a, b), (what, key)


@pytest.mark.parametrize("name", list(CASES))
def test_same_batches_as_torchrl_collector(name, tmp_path, monkeypatch):
    overrides = overrides_of(name)
    theirs, their_carrier, their_rng = collect(overrides, tmp_path / "torchrl", monkeypatch, False, BATCHES)
    ours, our_carrier, our_rng = collect(overrides, tmp_path / "lean", monkeypatch, True, BATCHES)
    ends = torch.stack([b["next", "done"] for b in theirs]).sum()
    assert ends > 0, "the compared batches must cross episode ends"
    assert "collector" not in theirs[0].keys() and not any(k.startswith("_") for k in theirs[0].keys())
    for i, (a, b) in enumerate(zip(ours, theirs)):
        assert a.names == b.names and a["next"].names == b["next"].names
        assert_same_tensordict(a, b, f"batch {i}")
    assert_same_tensordict(our_carrier, their_carrier, "carrier")  # what checkpoints save
    assert torch.equal(our_rng, their_rng), "the collectors drew different random numbers"


def test_pixel_batches_have_torchrl_collectors_layout(tmp_path, monkeypatch):
    """Rendered frames (ToTensorImage, GrayScale, ResizeImage on the env): MuJoCo's offscreen frames differ between two
    env instances in one process (two TorchRL Collectors' batches differ too), so only the layout is compared, and each
    step's observation is the previous step's next observation wherever no episode ended."""
    overrides = [
        "env=halfcheetah",
        "env.pixels=true",
        "env.image_size=36",
        "algo=ppo",
        "network=cnn",
        "env.max_steps=6",
        "env.num_envs=2",
        f"algo.steps_per_batch={STEPS}",
        "progress=none",
    ]
    theirs, their_carrier, _ = collect(overrides, tmp_path / "torchrl", monkeypatch, False, 2)
    ours, our_carrier, _ = collect(overrides, tmp_path / "lean", monkeypatch, True, 2)
    for a, b in [*zip(ours, theirs), (our_carrier, their_carrier)]:
        assert set(a.keys(True, True)) == set(b.keys(True, True)) and a.batch_size == b.batch_size
        for key in b.keys(True, True):
            assert (a[key].dtype, a[key].shape, a[key].device) == (b[key].dtype, b[key].shape, b[key].device), key
    steps = torch.cat(ours, dim=1)
    assert steps["observation"].dtype == torch.uint8 and steps["next", "done"].any()
    carried = ~steps["next", "done"][:, :-1, 0]
    assert torch.equal(steps["observation"][:, 1:][carried], steps["next", "observation"][:, :-1][carried])


@pytest.mark.parametrize("name", ["cartpole-dqn-3", "halfcheetah-sac-1", "pendulum-ddpg-3", "catch-dqn_cnn-2"])
def test_random_phase_batch_is_the_batches_it_stands_for(name, tmp_path, monkeypatch):
    """random_phase_frames: the first batch spans three random batches, the last random batch has the normal size,
    and their steps are those of TorchRL's batches, one after the other."""
    budget = ["train.frames=100000", "eval.every=0", "checkpoint.every=100000"]  # no batch end the loop must see
    overrides = [*overrides_of(name, random_batches=4), *budget]
    theirs, their_carrier, their_rng = collect(overrides, tmp_path / "torchrl", monkeypatch, False, 5)
    ours, our_carrier, our_rng = collect(overrides, tmp_path / "lean", monkeypatch, True, 3, random_phase_frames=10**6)
    assert [b.shape[-1] for b in ours] == [3 * STEPS, STEPS, STEPS]
    assert_same_tensordict(ours[0], torch.cat(theirs[:3], dim=1), "the large random batch")
    assert_same_tensordict(ours[1], theirs[3], "the last random batch")
    assert_same_tensordict(ours[2], theirs[4], "the first policy batch")
    assert_same_tensordict(our_carrier, their_carrier, "carrier")
    assert torch.equal(our_rng, their_rng)


def test_a_checkpointed_rollout_resumes_in_a_fresh_collector(tmp_path, monkeypatch):
    """unified.checkpoint's rollout_state / load_rollout_state on LeanCollector: a collector built from another
    seed, given the saved open rollout, env state and random state, collects what the first would have."""
    overrides = overrides_of("cartpole-reinforce_lstm-3")
    with monkeypatch.context() as patch:
        patch.setattr(lean, "RANDOM_PHASE_FRAMES", 0)
        first = Experiment(compose_config(overrides), tmp_path / "a")
        collector = first.make_collector()
        batches = iter(collector)
        next(batches)
        saved, rng = ckpt.rollout_state(collector, first.env), rng_states()
        expected = next(batches)
        other = Experiment(compose_config([*overrides, "seed=7"]), tmp_path / "b")
        resumed = other.make_collector()
    assert isinstance(resumed, LeanCollector)
    exact, _ = ckpt.load_rollout_state(resumed, other.env, saved, tmp_path)
    set_rng_states(rng)
    other.algo.load_state_dict(first.algo.state_dict())
    assert exact
    assert_same_tensordict(next(iter(resumed)), expected, "the batch after the checkpoint")


# ------------------------------------------------------------------ the random phase in large batches, end to end
def rows(path, skip=("seconds", "fps")):
    with open(path, newline="") as fh:
        return [{k: v for k, v in row.items() if k not in skip} for row in csv.DictReader(fh)]


def train(overrides, run_dir, monkeypatch, use_lean: bool):
    """An Experiment trained to its budget; the steps of each batch it learned from, and its checkpoints' frames."""
    sizes, saves = [], []
    with monkeypatch.context() as patch:
        if not use_lean:
            patch.setattr(LeanCollector, "takes", classmethod(lambda cls, env, policy=None: False))
        save = ckpt.save_checkpoint

        def counted_save(folder, frames, *args, **kwargs):
            saves.append(frames)
            return save(folder, frames, *args, **kwargs)

        patch.setattr(ckpt, "save_checkpoint", counted_save)
        run_dir.mkdir()
        experiment = Experiment(compose_config(overrides), run_dir)
        update = experiment.algo.update
        experiment.algo.update = lambda batch, buffer: sizes.append(batch.shape[-1]) or update(batch, buffer)
        experiment.train()
    return experiment, sizes, saves


RANDOM_PHASE = {
    # one frame per batch (steps_per_batch=1), as SAC and TD3 train; evaluations and checkpoints inside the random phase
    "sac-pendulum-2": [
        "algo=sac",
        "env=pendulum",
        "env.num_envs=2",
        "algo.learning_starts=300",
        "train.frames=360",
        "eval.every=128",
        "checkpoint.every=200",
    ],
    # DQN anneals epsilon by its first learning batch's size: the last random batch must have the normal size
    "dqn-cartpole-4": [
        "algo=dqn",
        "env=cartpole",
        "env.num_envs=4",
        "algo.learning_starts=302",
        "train.frames=400",
        "eval.every=0",
        "algo.eps_frames=200",
    ],
    # the budget ends inside the random phase
    "td3-halfcheetah-1-budget": [
        "algo=td3",
        "env=halfcheetah",
        "env.num_envs=1",
        "algo.learning_starts=500",
        "train.frames=250",
        "eval.every=100",
    ],
}


@pytest.mark.parametrize("name", list(RANDOM_PHASE))
def test_random_phase_in_large_batches_learns_what_one_batch_at_a_time_learns(name, tmp_path, monkeypatch):
    overrides = [
        *RANDOM_PHASE[name],
        "algo.steps_per_batch=1",
        "algo.batch_size=32",
        "metrics.window=16",
        "eval.steps=20",
        "checkpoint.keep=100",
        "checkpoint.every_seconds=null",
        "progress=none",
    ]
    one, one_sizes, one_saves = train(overrides, tmp_path / "torchrl", monkeypatch, use_lean=False)
    big, big_sizes, big_saves = train(overrides, tmp_path / "lean", monkeypatch, use_lean=True)
    assert set(one_sizes) == {1} and max(big_sizes) > 20 and len(big_sizes) < len(one_sizes) / 3
    assert big.frames == one.frames and big_saves == one_saves
    a, b = one.replay_buffer, big.replay_buffer
    assert len(a) == len(b) == one.frames and a.write_count == b.write_count
    assert_same_tensordict(b.storage._storage[: len(b)], a.storage._storage[: len(a)], "replay buffer")
    theirs, ours = one.algo.state_dict(), big.algo.state_dict()
    for module, params in theirs["modules"].items():
        for key, value in params.items():
            assert torch.equal(ours["modules"][module][key], value), (module, key)
    assert ours["extra"] == theirs["extra"]
    assert rows(tmp_path / "lean" / "eval.csv") == rows(tmp_path / "torchrl" / "eval.csv")
    windows = ("window", "frames", "reward")
    assert [{k: r[k] for k in windows} for r in rows(tmp_path / "lean" / "metrics.csv")] == [
        {k: r[k] for k in windows} for r in rows(tmp_path / "torchrl" / "metrics.csv")
    ]


def test_random_phase_batches_stop_where_the_loop_must_look(tmp_path):
    """LeanCollector._batch_steps: never past random_phase_limit() (rounded up to whole batches), never more than
    random_phase_frames, and the last random batch of the normal size."""
    experiment = Experiment(
        compose_config(
            [
                "env=cartpole",
                "algo=dqn",
                "env.num_envs=2",
                "algo.steps_per_batch=2",
                "algo.learning_starts=100",
                "progress=none",
            ]
        ),
        tmp_path,
    )
    limits = iter([30, 1, 10**6, 10**6, 10**6, 10**6])
    collector = LeanCollector(
        experiment.env,
        experiment.algo.collect_policy,
        frames_per_batch=4,
        init_random_frames=100,
        random_phase_frames=40,
        random_phase_limit=lambda: next(limits),
    )
    frames = [batch.numel() for _, batch in zip(range(6), collector)]
    assert frames == [32, 4, 40, 20, 4, 4]  # 30 -> 32; 1 -> one batch; 40 at most; 76 + 20 leaves one random batch
    collector.shutdown()


# ------------------------------------------------------------------ what LeanCollector takes, and its API
def test_takes_only_envs_it_knows(tmp_path, monkeypatch):
    from torchrl.envs import StepCounter, TransformedEnv

    from unified.envs import gym as gym_env
    from unified.envs import make_env

    cartpole = make_env(compose_config(["env=cartpole"]).env, 2, torch.device("cpu"), 0)
    assert LeanCollector.takes(cartpole)
    assert not LeanCollector.takes(TransformedEnv(cartpole, StepCounter()))  # a transform unified does not add
    with monkeypatch.context() as patch:  # TorchRL's GymWrapper (the gym adapter's fallback for other spaces)
        patch.setattr(gym_env, "lean_vector_env", lambda vec: False)
        wrapped = make_env(compose_config(["env=gym"]).env, 2, torch.device("cpu"), 0)
    assert not LeanCollector.takes(wrapped)
    with pytest.raises(TypeError, match="Collector"):
        LeanCollector(wrapped, None, frames_per_batch=4)
    from torchrl.modules import Actor

    specced = Actor(torch.nn.LazyLinear(1), in_keys=["observation"], spec=cartpole.full_action_spec_unbatched)
    assert not LeanCollector.takes(cartpole, specced)  # Collector reads its output keys from the spec: not mirrored
    overrides = ["env=cartpole", "algo=ppo", "env.num_envs=2", "progress=none", "fast=false"]
    experiment = Experiment(compose_config(overrides), tmp_path)
    collector = experiment.make_collector()  # fast=false: TorchRL's own modules, and its own collector
    assert type(collector) is Collector
    collector.shutdown()


def test_collector_api(tmp_path):
    experiment = Experiment(
        compose_config(["env=cartpole", "algo=ppo", "env.num_envs=2", "algo.steps_per_batch=4", "progress=none"]),
        tmp_path,
    )
    collector = LeanCollector(experiment.env, experiment.algo.collect_policy, frames_per_batch=8, total_frames=20)
    assert len(collector) == 3  # as Collector: whole batches, the last one past total_frames
    assert sum(batch.numel() for batch in collector) == 24 and experiment.env.is_closed
    assert collector.set_seed(5) == experiment.env.set_seed(5)
    state = collector.state_dict()
    assert state["frames"] == 24 and "policy_state_dict" in state
    collector.load_state_dict({**state, "frames": 8})
    assert collector._frames == 8
    collector.shutdown()
    assert collector.closed


def resolve(path: str):
    """The object a dotted path names: the longest importable module, then attributes."""
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(path)


def test_internals_it_relies_on_exist():
    """Each private attribute unified.fast.internals lists for the collector is still there (the list is what an
    upgrade of torchrl or tensordict must check); instance attributes are looked up on an instance."""
    import inspect

    from unified.envs import make_env
    from unified.fast.internals import INTERNALS

    env = make_env(compose_config(["env=cartpole"]).env, 2, torch.device("cpu"), 0)
    common = inspect.getsource(importlib.import_module("torchrl.envs.common"))
    on_instances = {
        "torchrl.collectors.Collector._carrier": lambda: Collector(env, None, frames_per_batch=2)._carrier is not None,
        "tensordict.TensorDict._tensordict": lambda: isinstance(TensorDict({}, [])._tensordict, dict),
        "torchrl.envs.utils._StepMDP.exclude_from_root": lambda: "next" in env._step_mdp.exclude_from_root,
        "torchrl.envs.utils._StepMDP.keys_from_next": lambda: "observation" in env._step_mdp.keys_from_next,
        # looked up in an env's __dict__, absent unless set: the names TorchRL's step_and_maybe_reset reads there
        "torchrl.envs.EnvBase._torchrl_native_autoreset": lambda: '"_torchrl_native_autoreset"' in common,
        "torchrl.envs.EnvBase._compiled_step_and_maybe_reset": lambda: '"_compiled_step_and_maybe_reset"' in common,
    }
    paths = [
        "torchrl.envs.EnvBase._step",
        "torchrl.envs.EnvBase._reset",
        "torchrl.envs.TransformedEnv._step",
        "torchrl.envs.TransformedEnv._reset",
        "torchrl.envs.EnvBase._step_mdp",
        "torchrl.envs.EnvBase._supports_set_state",
        "torchrl.envs.Transform._post_step_mdp_hooks",
        "torchrl.data.Categorical._undefined_n",
        "tensordict.TensorDict._new_unsafe",
        "tensordict.TensorDict._set_str",
        *on_instances,
    ]
    listed = {e.name for e in INTERNALS if "unified/fast/collector.py" in e.used_in}
    assert listed <= {path.rsplit(".", 1)[1] for path in paths}  # every listed one is checked here
    for path in paths:
        if path in on_instances:
            assert on_instances[path](), path
        else:
            resolve(path)  # AttributeError when it is gone
