"""env=atari: the standard protocol against gymnasium's own AtariPreprocessing, whole-game unclipped scores in the
metrics, the evaluation protocol, env=gym ALE ids, bad input, the envpool backend and a smoke run per preset."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch

from conftest import TINY, compose_config, run_config, run_main

pytest.importorskip("ale_py", reason="env=atari needs ale-py (pip install -e '.[atari]')")
pytest.importorskip("cv2", reason="gymnasium's AtariPreprocessing needs opencv (pip install -e '.[atari]')")

import gymnasium  # noqa: E402
from gymnasium.wrappers import AtariPreprocessing  # noqa: E402

from unified.envs import make_env  # noqa: E402
from unified.envs.atari import AtariConfig, EpisodicLife, FireReset  # noqa: E402
from unified.envs.base import GAME_OVER, innermost_env  # noqa: E402
from unified.envs.gym import register_ale_envs  # noqa: E402
from unified.envs.normalization import RAW_REWARD  # noqa: E402

CPU = torch.device("cpu")
HAS_ENVPOOL = importlib.util.find_spec("envpool") is not None


@pytest.fixture(autouse=True)
def one_torch_thread():
    """As runs do (threads=1): on shared cores, torch's thread pool makes each small stack and copy slow."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _reference(game: str, sticky: float = 0.25) -> gymnasium.Env:
    """gymnasium's own preprocessing on a frameskip=1 v5 game: what our copies must observe."""
    register_ale_envs("the test")
    base = gymnasium.make(f"ALE/{game}-v5", frameskip=1, repeat_action_probability=sticky, full_action_space=False)
    return AtariPreprocessing(base, noop_max=30, frame_skip=4, screen_size=84, grayscale_obs=True, scale_obs=False)


def _rollout(env, steps: int, seed: int = 0):
    generator = torch.Generator().manual_seed(seed)
    n = env.batch_size[0]
    actions = torch.randint(env.action_spec.space.n, (steps, n), generator=generator)
    td = env.reset()
    out = []
    for t in range(steps):
        td["action"] = actions[t]
        td, next_td = env.step_and_maybe_reset(td)
        out.append(td["next"].clone())
        td = next_td
    return torch.stack(out, dim=1)  # [n, steps]


@pytest.mark.parametrize("sticky", [0.25, 0.0])
def test_observations_equal_gymnasium_atari_preprocessing_on_the_same_seeded_frames(sticky):
    cfg = AtariConfig(game="Pong", frame_stack=4, sticky_actions=sticky, fire_reset=False)
    env = make_env(cfg, 1, CPU, seed=7, training=False)
    reference = _reference("Pong", sticky)
    reference.reset(seed=7)  # make_env's set_seed
    frames = [reference.reset()[0]]  # the env.reset() below
    td = env.reset()
    assert td["observation"].shape == (1, 4, 84, 84) and td["observation"].dtype == torch.uint8
    assert np.array_equal(td["observation"][0, -1].numpy(), frames[-1])
    actions = np.random.default_rng(0).integers(0, env.action_spec.space.n, 150)
    for action in actions:
        td["action"] = torch.tensor([int(action)])
        td = env.step(td)["next"]
        obs, reward, terminated, truncated, _ = reference.step(int(action))
        frames.append(obs)
        stacked = td["observation"][0].numpy()
        assert np.array_equal(stacked[-1], obs) and np.array_equal(stacked[-2], frames[-2])
        assert td["reward"].item() == reward == td[RAW_REWARD].item()
        assert td["done"].item() == (terminated or truncated)


def test_training_rewards_are_clipped_and_the_game_score_is_kept_unclipped():
    env = make_env(AtariConfig(game="SpaceInvaders", frame_stack=1), 2, CPU, seed=0)
    rollout = _rollout(env, 150)
    raw, clipped = rollout[RAW_REWARD], rollout["reward"]
    assert raw.max() > 1, "SpaceInvaders' aliens score 5 to 30: the raw reward must be the game's"
    assert torch.equal(clipped, raw.sign())


def test_episodic_life_ends_episodes_at_life_loss_but_games_at_game_over():
    env = make_env(AtariConfig(game="Breakout", frame_stack=1), 2, CPU, seed=0)
    base = innermost_env(env)
    assert all(isinstance(_find(copy, EpisodicLife), EpisodicLife) for copy in base._env.envs)
    rollout = _rollout(env, 300)
    done, game_over = rollout["done"], rollout[GAME_OVER]
    assert game_over.any() and done.sum() > game_over.sum()  # lives lost without the game ending
    assert not (game_over & ~done).any()  # a game over is always an episode end


def test_metrics_count_whole_games_with_unclipped_scores(tmp_path):
    from unified.loop.experiment import Experiment
    from unified.metrics.episodes import episode_returns

    overrides = ["env=atari", "env.game=Breakout", "env.num_envs=2", "algo=ppo", "algo.steps_per_batch=300", *TINY]
    experiment = Experiment(compose_config(overrides), tmp_path / "run")
    seen = []
    add_batch = experiment.metrics.add_batch
    experiment.metrics.add_batch = lambda *a, **k: seen.append(add_batch(*a, **k)[0]) or (seen[-1], [])
    collector = experiment.make_collector()
    batch = next(iter(collector))
    collector.shutdown()
    experiment._account(batch, {}, 0.0, 1.0, 1.0)
    after = batch["next"]
    games = episode_returns(after[RAW_REWARD].reshape(2, -1), after[GAME_OVER].reshape(2, -1))
    lives = episode_returns(after["reward"].reshape(2, -1), after["done"].reshape(2, -1))
    assert games and len(lives) > len(games)
    assert seen == [games]


def test_eval_env_plays_whole_games_without_clipping(tmp_path):
    from unified.loop.experiment import Experiment

    overrides = ["env=atari", "env.game=SpaceInvaders", "env.num_envs=1", "algo=ppo", *TINY]
    experiment = Experiment(compose_config(overrides), tmp_path / "run")
    train, evaluation = innermost_env(experiment.env), innermost_env(experiment.eval_env)
    assert train.clip_rewards and _find(train._env.envs[0], EpisodicLife).enabled
    assert not evaluation.clip_rewards and not _find(evaluation._env.envs[0], EpisodicLife).enabled
    rollout = _rollout(make_env(AtariConfig(game="Breakout", frame_stack=1), 2, CPU, 0, training=False), 300)
    assert torch.equal(rollout["done"], rollout[GAME_OVER]) and rollout["done"].any()
    rollout = _rollout(make_env(AtariConfig(game="SpaceInvaders", frame_stack=1), 1, CPU, 0, training=False), 150)
    assert torch.equal(rollout["reward"], rollout[RAW_REWARD]) and rollout["reward"].max() > 1


def test_fire_reset_only_where_the_game_has_fire():
    env = make_env(AtariConfig(game="Breakout", frame_stack=1), 1, CPU, 0)
    assert isinstance(innermost_env(env)._env.envs[0], FireReset)
    env = make_env(AtariConfig(game="Freeway", frame_stack=1), 1, CPU, 0)  # NOOP, UP, DOWN: no FIRE
    assert _find(innermost_env(env)._env.envs[0], FireReset) is None


def test_unknown_game_is_one_line_naming_how_to_list_the_games(tmp_path):
    result = run_main("env=atari", "env.game=Pongg", "progress=none", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert "did you mean Pong" in lines[0] and "gymnasium.register_envs(ale_py)" in lines[0]
    assert not list(tmp_path.iterdir()), "a refused run left a folder"


def test_gym_ale_id_is_registered_and_raw_screens_name_env_atari(tmp_path):
    result = run_main("env=gym", "env.id=ALE/Pong-v5", "progress=none", cwd=tmp_path)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "env=atari env.game=Pong" in result.stderr
    cfg = compose_config(["env=gym", "env.id=ALE/Pong-v5", "+env.kwargs.obs_type=ram"]).env
    env = make_env(cfg, 2, CPU, 0)  # "Namespace ALE not found" unless ale-py's envs were registered
    ram = env.observation_spec["observation"]
    assert ram.shape == (2, 128) and ram.dtype == torch.float32  # bytes as floats: an MLP takes them
    cfg = compose_config(["env=gym", "env.id=ALE/Pong-v5", "env.pixels=true", "env.image_size=42"]).env
    assert make_env(cfg, 1, CPU, 0).observation_spec["observation"].shape == (1, 1, 42, 42)


def test_normalize_reward_on_atari_is_refused():
    from unified.common.errors import UserError

    with pytest.raises(UserError, match="env.normalize_reward=false"):
        make_env(AtariConfig(normalize_reward=True), 1, CPU, 0)


@pytest.mark.skipif(not HAS_ENVPOOL, reason="env.backend=envpool needs envpool (pip install -e '.[atari]')")
def test_envpool_backend_has_our_data_and_protocol():
    gym_env = make_env(AtariConfig(game="Breakout", frame_stack=4), 2, CPU, 0)
    pool = make_env(AtariConfig(game="Breakout", frame_stack=4, backend="envpool"), 2, CPU, 0)
    for key in ("observation", RAW_REWARD, GAME_OVER):
        a, b = gym_env.observation_spec[key], pool.observation_spec[key]
        assert (a.shape, a.dtype) == (b.shape, b.dtype), key
    assert pool.action_spec.space.n == gym_env.action_spec.space.n
    rollout = _rollout(pool, 250)
    assert rollout["observation"].shape == (2, 250, 4, 84, 84) and rollout["reward"].shape == (2, 250, 1)
    assert torch.equal(rollout["reward"], rollout[RAW_REWARD].sign())
    done, game_over = rollout["done"], rollout[GAME_OVER]
    assert game_over.any() and done.sum() > game_over.sum() and not (game_over & ~done).any()
    # evaluation: no episodic life (Breakout's random play loses a life every ~25 steps), games cut at 60 steps
    cfg = AtariConfig(game="Breakout", backend="envpool", max_steps=60)
    evaluation = _rollout(make_env(cfg, 2, CPU, 0, training=False), 130)
    assert torch.equal(evaluation["done"], evaluation[GAME_OVER]) and evaluation["done"].sum() == 4
    assert torch.equal(evaluation["reward"], evaluation[RAW_REWARD])
    # seeded: the same seed plays the same frames
    again = _rollout(make_env(AtariConfig(game="Breakout", frame_stack=4, backend="envpool"), 2, CPU, 0), 50)
    assert torch.equal(again["observation"], rollout["observation"][:, :50])


def _same_steps(a, b, steps: int, seed: int = 0) -> int:
    """Steps both envs with the same random actions until either's episode ends; the steps they agreed on."""
    generator = torch.Generator().manual_seed(seed)
    ta, tb = a.reset(), b.reset()
    for step in range(steps):
        action = torch.randint(a.action_spec.space.n, (1,), generator=generator)
        ta["action"], tb["action"] = action, action.clone()
        ta, tb = a.step(ta)["next"], b.step(tb)["next"]
        for key in ("observation", "reward", RAW_REWARD, "done", GAME_OVER):
            assert torch.equal(ta[key], tb[key]), (step, key)
        if ta["done"].any():
            return step + 1
    return steps


@pytest.mark.skipif(not HAS_ENVPOOL, reason="env.backend=envpool needs envpool (pip install -e '.[atari]')")
@pytest.mark.parametrize("game,training", [("Breakout", True), ("Pong", False)])
def test_envpool_plays_the_same_frames_as_gymnasium_until_its_reset_step(game, training):
    """Without sticky actions (random), with one no-op and no fire reset (envpool's own differs), both backends
    give equal frames, rewards and ends up to the first episode end, after which envpool takes its reset step."""
    same = dict(game=game, frame_stack=4, sticky_actions=0.0, noop_max=1, fire_reset=False)
    gym_env = make_env(AtariConfig(**same), 1, CPU, 3, training=training)
    pool = make_env(AtariConfig(backend="envpool", **same), 1, CPU, 3, training=training)
    assert _same_steps(gym_env, pool, 120) >= 20


def test_a_reset_that_follows_no_life_loss_restarts_the_game():
    same = dict(game="Pong", frame_stack=1, sticky_actions=0.0, noop_max=1, fire_reset=False)
    training = make_env(AtariConfig(**same), 1, CPU, 0)
    evaluation = make_env(AtariConfig(**same), 1, CPU, 0, training=False)
    assert _same_steps(training, evaluation, 30) == 30


@pytest.mark.skipif(not HAS_ENVPOOL, reason="env.backend=envpool needs envpool (pip install -e '.[atari]')")
def test_envpool_without_noops_is_refused_before_it_crashes():
    from unified.common.errors import UserError

    with pytest.raises(UserError, match="env.noop_max=1 or more"):
        make_env(AtariConfig(backend="envpool", noop_max=0), 1, CPU, 0)


def test_atari_ppo_preset_smoke(tmp_path):
    small = ["env.num_envs=2", "algo.steps_per_batch=32", "algo.minibatches=2", "eval.episodes=null"]
    summary = run_config(["experiment=atari_ppo", *small, *TINY, "train.frames=128", "eval.every=0"], tmp_path)
    assert summary["frames"] == 128


def test_atari_dqn_preset_smoke_stores_each_frame_once(tmp_path):
    from unified.algorithms.frame_storage import FrameStackStorage
    from unified.loop.experiment import Experiment

    small = ["algo.buffer_size=256", "algo.learning_starts=32", "algo.batch_size=8", "eval.episodes=null"]
    overrides = ["experiment=atari_dqn", *small, *TINY, "train.frames=96", "eval.every=0"]
    probe = Experiment(compose_config(overrides), tmp_path / "probe")
    assert isinstance(probe.replay_buffer.storage, FrameStackStorage)
    assert run_config(overrides, tmp_path / "run")["frames"] == 96
    # a run started from the checkpoint trains with the training protocol; mode=record, which steps the training
    # env, with the evaluation protocol
    for mode, protocol in (("train", True), ("record", False)):
        loaded = Experiment(compose_config([*overrides, f"mode={mode}"]), tmp_path / mode)
        loaded.load_weights(str(tmp_path / "run"), full=False)
        train = innermost_env(loaded.env)
        assert train.clip_rewards == protocol == _find(train._env.envs[0], EpisodicLife).enabled, mode


def _find(env, cls):
    while True:
        if isinstance(env, cls):
            return env
        if not isinstance(env, gymnasium.Wrapper):
            return None
        env = env.env


@pytest.mark.parametrize("game", ["Breakout", "SpaceInvaders"])
def test_resume_without_sticky_actions_is_exact_emulator_and_wrappers_included(game):
    from test_env_state import check_resume

    # games end (and restart) on both sides of the save
    cfg = AtariConfig(game=game, frame_stack=4, max_steps=40, sticky_actions=0.0)
    check_resume(lambda seed: make_env(cfg, 2, CPU, seed), 50, 60)


def test_resume_with_sticky_actions_says_it_is_not_exact():
    from unified.envs.base import env_state, env_state_exact

    exact, reason = env_state_exact(env_state(make_env(AtariConfig(game="Pong"), 1, CPU, 0)))
    assert not exact and "sticky actions" in reason
