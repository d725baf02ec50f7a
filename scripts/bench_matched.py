"""unified against Stable-Baselines3 and CleanRL at matched settings: the frameworks, not the presets.

Each case of scripts/matched_cases.py (PPO on CartPole-v1 and HalfCheetah-v5, DQN on CartPole-v1, SAC and
TD3 on HalfCheetah-v5) runs on every side with the same gymnasium env, n_envs, hyperparameters, network
and gradient steps per frame; single-threaded torch on the CPU everywhere. Per run, each side reports the
seconds of its phases (scripts/matched_cases.PHASES):
  - random phase (off-policy): `learning_starts` frames of uniformly random actions;
  - collection: the frames the policy collects (acting, env step, storing), updates excluded;
  - updates: gradient steps (replay sampling or minibatching, losses, backward, optimisers, targets);
  - learning loop: the frames the policy collects and learns from, over collection + update seconds;
  - whole loop: the training loop's wall time, from the first env step to the last update.
The off-policy cases are weighted like the start of a real run: a short random phase, then more frames learned
from (SAC and TD3: 2k random frames, then 3k learned ones), and the random phase is reported on its own.
The table gives frames/s of each phase for unified, and each peer's ratio unified / peer (above 1: unified
is faster), the median over --pairs interleaved rounds of the per-round ratio (scripts/timing.py; the
order of the sides reverses every other round). Update throughput is counted per gradient step, so a side
taking one learning phase more or less (each library starts learning at a slightly different frame) is
not favoured; the whole loop is frames/s of everything.

How each side is timed: unified through `Experiment.train` (its `_account` receives each batch's start,
collected and learned times); SB3 by wrapping the model's `collect_rollouts` and `train` (its PPO computes
GAE inside collect_rollouts, ours and CleanRL's in the update); CleanRL's loops, vendored into
scripts/peers/cleanrl.py, by timers around their own phases. SB3 learns once `num_timesteps >
learning_starts`, unified once `frames >= learning_starts`: SB3 gets learning_starts - 1 so both take the
same learning phases.

Needs the bench extra: `.venv/bin/pip install -e ".[bench]"` (stable-baselines3).

    .venv/bin/python scripts/bench_matched.py --markdown               # all cases, 3 pairs: ~15 minutes on 2 cores
    .venv/bin/python scripts/bench_matched.py --cases ppo_cartpole --pairs 5
    .venv/bin/python scripts/bench_matched.py --quick                  # seconds per case: every side runs
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import torch  # noqa: E402

from matched_cases import CASES, PHASES, quick  # noqa: E402
from timing import interleaved, ratio  # noqa: E402

SEED = 100


# ---------------------------------------------------------------------------- unified
def ours_overrides(case: dict, seed: int) -> list[str]:
    """unified-run's command line for a case."""
    c = case
    total = c.get("learning_starts", 0) + c["frames"]
    common = [
        "env=gym",
        f"env.id={c['env_id']}",
        f"env.num_envs={c['n_envs']}",
        "network=mlp",
        f"network.hidden=[{','.join(map(str, c['hidden']))}]",
        f"network.activation={c['activation']}",
        f"algo={c['algo']}",
        f"algo.lr={c['lr']}",
        f"algo.gamma={c['gamma']}",
        f"train.frames={total}",
        f"seed={seed}",
        "eval.every=0",
        f"checkpoint.every={10 * total}",
        "checkpoint.every_seconds=null",
        "progress=none",
        "threads=1",
        "device=cpu",
        "metrics.window=1000",
    ]
    if c["algo"] == "ppo":
        batch = c["n_envs"] * c["n_steps"]
        return common + [
            f"algo.steps_per_batch={c['n_steps']}",
            f"algo.epochs={c['epochs']}",
            f"algo.minibatches={batch // c['minibatch_size']}",
            f"algo.lmbda={c['gae_lambda']}",
            f"algo.clip_epsilon={c['clip']}",
            f"algo.entropy_coeff={c['ent_coef']}",
            f"algo.critic_coeff={c['vf_coef']}",
            f"algo.max_grad_norm={c['max_grad_norm']}",
            f"algo.normalize_advantage={c['normalize_advantage']}",
        ]
    off = common + [
        f"algo.steps_per_batch={c['train_freq']}",
        f"algo.updates_per_batch={c['gradient_steps']}",
        f"algo.batch_size={c['batch_size']}",
        f"algo.buffer_size={c['buffer_size']}",
        f"algo.learning_starts={c['learning_starts']}",
    ]
    if c["algo"] == "dqn":
        # SB3 copies the target every target_update_interval env steps, during collection: the same number of
        # copies per gradient step here, where the interval counts gradient steps
        copies_every = max(
            1, round(c["target_update_interval"] * c["gradient_steps"] / (c["train_freq"] * c["n_envs"]))
        )
        return off + [
            f"algo.target_update_interval={copies_every}",
            "algo.tau=0.0",
            f"algo.eps_start={c['eps_start']}",
            f"algo.eps_end={c['eps_end']}",
            f"algo.eps_frames={c['eps_frames']}",
            "algo.max_grad_norm=10.0",
        ]
    off += [f"algo.critic_lr={c['lr']}", f"algo.tau={c['tau']}", "algo.critic_action_layer=0"]
    if c["algo"] == "sac":
        return off + [f"algo.alpha_lr={c['lr']}", "algo.alpha_init=1.0"]
    return off + [
        f"algo.policy_delay={c['policy_delay']}",
        f"algo.policy_noise={c['target_noise']}",
        f"algo.noise_clip={c['noise_clip']}",
        f"algo.exploration_noise={c['exploration_noise']}",
    ]


def run_ours(case: dict, seed: int) -> dict:
    from unified.config.schemas import compose_config
    from unified.loop.experiment import Experiment

    class Timed(Experiment):
        """Experiment whose `_account` also adds up each batch's collection and learning times."""

        def _account(self, batch, scalars, start, collected, learned):
            t = self.timings
            t.setdefault("first", start)
            if self.algo.init_random_frames > self.frames:  # collected with random actions
                t["random_frames"] += batch.numel()
                t["random_s"] += (collected - start) + (
                    0.0 if scalars else learned - collected
                )  # storing counts as theirs, as the peers'
            else:
                t["frames"] += batch.numel()
                t["collect_s"] += collected - start
            if scalars:  # this batch was learned from (a random batch too: the one at learning_starts)
                t["update_s"] += learned - collected
                t["updates"] += updates_per_batch(case)
            super()._account(batch, scalars, start, collected, learned)
            t["last"] = time.perf_counter()

    cfg = compose_config(ours_overrides(case, seed))
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "run").mkdir()
        experiment = Timed(cfg, Path(tmp) / "run")
        experiment.timings = dict.fromkeys(PHASES, 0.0)
        experiment.train()
    t = experiment.timings
    t["loop_s"] = t.pop("last") - t.pop("first")
    return t


def updates_per_batch(case: dict) -> int:
    """Gradient steps per learning phase: PPO's epochs x minibatches, the off-policy ones' gradient_steps."""
    if case["algo"] == "ppo":
        return case["epochs"] * (case["n_envs"] * case["n_steps"] // case["minibatch_size"])
    return case["gradient_steps"]


# ---------------------------------------------------------------------------- Stable-Baselines3
def run_sb3(case: dict, seed: int) -> dict:
    import numpy as np
    from stable_baselines3 import DQN, PPO, SAC, TD3
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.noise import NormalActionNoise

    c = case
    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[c["activation"]]
    env = make_vec_env(c["env_id"], n_envs=c["n_envs"], seed=seed)
    common = dict(learning_rate=c["lr"], gamma=c["gamma"], seed=seed, device="cpu", verbose=0)
    total = c.get("learning_starts", 0) + c["frames"]
    if c["algo"] == "ppo":
        model = PPO(
            "MlpPolicy",
            env,
            n_steps=c["n_steps"],
            batch_size=c["minibatch_size"],
            n_epochs=c["epochs"],
            gae_lambda=c["gae_lambda"],
            clip_range=c["clip"],
            ent_coef=c["ent_coef"],
            vf_coef=c["vf_coef"],
            max_grad_norm=c["max_grad_norm"],
            normalize_advantage=c["normalize_advantage"],
            policy_kwargs=dict(net_arch=dict(pi=c["hidden"], vf=c["hidden"]), activation_fn=activation),
            **common,
        )
    else:
        off = dict(
            buffer_size=c["buffer_size"],
            learning_starts=c["learning_starts"] - 1,
            batch_size=c["batch_size"],
            tau=c["tau"],
            train_freq=c["train_freq"],
            gradient_steps=c["gradient_steps"],
            **common,
        )
        net = dict(net_arch=c["hidden"], activation_fn=activation)
        if c["algo"] == "dqn":
            model = DQN(
                "MlpPolicy",
                env,
                target_update_interval=c["target_update_interval"],
                exploration_initial_eps=c["eps_start"],
                exploration_final_eps=c["eps_end"],
                exploration_fraction=c["eps_frames"] / total,
                max_grad_norm=10.0,
                policy_kwargs=net,
                **off,
            )
        elif c["algo"] == "sac":
            model = SAC("MlpPolicy", env, ent_coef="auto_1.0", policy_kwargs=net, **off)
        else:
            actions = env.action_space.shape[-1]
            model = TD3(
                "MlpPolicy",
                env,
                policy_delay=c["policy_delay"],
                target_policy_noise=c["target_noise"],
                target_noise_clip=c["noise_clip"],
                action_noise=NormalActionNoise(np.zeros(actions), c["exploration_noise"] * np.ones(actions)),
                policy_kwargs=net,
                **off,
            )
    t = dict.fromkeys(PHASES, 0.0)
    learning_starts = getattr(model, "learning_starts", 0) + 1  # the first frame the policy acts at (see the docstring)
    collect, train, setup = model.collect_rollouts, model.train, model._setup_learn

    def timed_collect(*args, **kwargs):
        before, start = model.num_timesteps, time.perf_counter()
        out = collect(*args, **kwargs)
        seconds, frames = time.perf_counter() - start, model.num_timesteps - before
        if c["algo"] != "ppo" and before < learning_starts - 1:
            t["random_frames"] += frames
            t["random_s"] += seconds
        else:
            t["frames"] += frames
            t["collect_s"] += seconds
        return out

    def timed_train(*args, **kwargs):
        start = time.perf_counter()
        out = train(*args, **kwargs)
        t["update_s"] += time.perf_counter() - start
        if c["algo"] != "ppo":
            t["updates"] += kwargs["gradient_steps"] if "gradient_steps" in kwargs else args[0]
        return out

    def timed_setup(*args, **kwargs):
        out = setup(*args, **kwargs)
        t["setup_end"] = time.perf_counter()
        return out

    model.collect_rollouts, model.train, model._setup_learn = timed_collect, timed_train, timed_setup
    model.learn(total_timesteps=total)
    t["loop_s"] = time.perf_counter() - t.pop("setup_end")
    if c["algo"] == "ppo":
        t["updates"] = updates_per_batch(case) * t["frames"] // (c["n_envs"] * c["n_steps"])
    env.close()
    return t


def run_cleanrl(case: dict, seed: int) -> dict:
    from peers import cleanrl

    return cleanrl.run(case, seed)


SIDES: dict[str, Callable[[dict, int], dict]] = {"unified": run_ours, "SB3": run_sb3, "CleanRL": run_cleanrl}


def cleanrl_has(algo: str) -> bool:
    try:
        from peers import cleanrl
    except ImportError:
        return False
    return algo in cleanrl.ALGOS


# ---------------------------------------------------------------------------- the table
def rates(t: dict, case: dict) -> dict:
    """frames/s of each phase; updates as frames/s too (frames per gradient step x gradient steps/s)."""
    if case["algo"] == "ppo":
        per_update = case["minibatch_size"] / case["epochs"]  # each frame is in `epochs` minibatches of minibatch_size
    else:
        per_update = case["train_freq"] * case["n_envs"] / case["gradient_steps"]
    out = {
        "collect": t["frames"] / t["collect_s"],
        "update": per_update * t["updates"] / t["update_s"] if t["update_s"] else float("nan"),
        "learning": t["frames"] / (t["collect_s"] + t["update_s"]),
        "loop": (t["frames"] + t["random_frames"]) / t["loop_s"],
    }
    if t["random_frames"]:
        out["random"] = t["random_frames"] / t["random_s"]
    return out


PHASE_NAMES = {
    "random": "random phase",
    "collect": "collection",
    "update": "updates",
    "learning": "learning loop",
    "loop": "whole loop",
}


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument(
        "--pairs", type=int, default=3, help="interleaved rounds per case (each: one run of every side)"
    )
    parser.add_argument("--sides", nargs="+", default=list(SIDES), choices=list(SIDES))
    parser.add_argument(
        "--quick", action="store_true", help="a few batches per case (a smoke run: the numbers mean little)"
    )
    parser.add_argument("--markdown", action="store_true", help="only the table (for docs/benchmarks.md)")
    args = parser.parse_args(argv)
    if args.pairs < 1:
        parser.error("--pairs must be positive")
    if "SB3" in args.sides and importlib.util.find_spec("stable_baselines3") is None:
        print(
            'bench_matched: stable-baselines3 is not installed; run `.venv/bin/pip install -e ".[bench]"` '
            "(or --sides unified CleanRL)",
            file=sys.stderr,
        )
        sys.exit(2)
    torch.set_num_threads(1)

    print("| case | phase | unified frames/s | " + " | ".join(f"vs {s}" for s in args.sides if s != "unified") + " |")
    print("|---|---|---|" + "---|" * (len(args.sides) - 1))
    for name in args.cases:
        case = quick(CASES[name]) if args.quick else CASES[name]
        sides = [s for s in args.sides if s != "CleanRL" or cleanrl_has(case["algo"])]
        runs: dict[str, list[dict]] = {s: [] for s in sides}

        def one(side: str, case=case, name=name, runs=runs) -> float:
            t = SIDES[side](case, SEED + len(runs[side]))
            runs[side].append(t)
            if not args.markdown:
                shown = ", ".join(f"{k} {v:,.0f}" for k, v in rates(t, case).items())
                print(f"#   {name} {side}: {shown} frames/s ({t['updates']:.0f} updates)", file=sys.stderr, flush=True)
            return t["loop_s"]

        interleaved(one, sides, args.pairs)
        measured = {s: [rates(t, case) for t in runs[s]] for s in sides}
        for phase in case.get("only", ("learning", "random", "collect", "update", "loop")):
            if phase not in measured["unified"][0]:
                continue
            ours = [r[phase] for r in measured["unified"]]
            cells = []
            for side in args.sides:
                if side == "unified":
                    continue
                if side not in measured:
                    cells.append("n/a")
                    continue
                cells.append(f"{ratio(ours, [r[phase] for r in measured[side]]):.2f}x")  # ours / theirs, frames/s
            print(
                f"| {name} | {PHASE_NAMES[phase]} | {statistics.median(ours):,.0f} | " + " | ".join(cells) + " |",
                flush=True,
            )


if __name__ == "__main__":
    main()
