"""Our PPO and DQN against Stable-Baselines3 on CartPole-v1, same machine, same run.

Two criteria, both measured in every run, as wall-clock training time and env steps:
- train: the mean return of the last 10 finished training episodes first reaches 475 (SB3's
  ep_info_buffer for SB3; our summary.json's target_return.train, unified/metrics/windows.py);
- eval: an evaluation of the greedy policy (1000 steps of a separately seeded env, every 2000
  frames, as our eval.every=2000 eval.steps=1000) first averages 475 per finished episode
  (DQN's exploring training episodes rarely pass the train test, so it is judged by this one).
The clocks count collection and learning only: setup and evaluations are outside them for both.
SB3 runs with RL Zoo's tuned CartPole-v1 hyperparameters (hyperparams/ppo.yml, dqn.yml), ours
with conf/experiment/cartpole_<algo>.yaml; single-threaded torch on the CPU for both.

So that the comparison holds up: the seeds are 100.. (the presets were tuned on seeds 0-2); which
side runs first alternates from seed to seed; a seed that never reaches the target counts as its
whole run (the budget's frames and the run's time, the median then marked >=), never dropped; and
the table names the env each side steps: SB3 gymnasium's CartPole-v1, ours by default the project's
native CartPole (env=cartpole, the same dynamics batched in torch), with `--ours-env gym` gymnasium's
CartPole-v1 through TorchRL's GymEnv.

Needs the bench extra: `.venv/bin/pip install -e ".[bench]"` (stable-baselines3, not a runtime
dependency).

    .venv/bin/python scripts/bench_peers.py               # seeds 100-104, ~5-8 minutes on 2 cores
    .venv/bin/python scripts/bench_peers.py --seeds 2 --algos ppo --ours-env gym
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from unified.config.schemas import compose_config  # noqa: E402
from unified.loop.launch import run_experiment  # noqa: E402

TARGET, LAST = 475.0, 10
EVAL_EVERY, EVAL_STEPS, EVAL_SEED = 2000, 1000, 1_000_003
# criterion ("train" | "eval") -> (frames, seconds), for those reached; "end" -> the whole run's (frames, seconds)
Reached = dict
ENVS = {
    "native": ("native CartPole (env=cartpole)", []),
    "gym": ("gymnasium CartPole-v1", ["env=gym", "env.id=CartPole-v1"]),
}

# RL Zoo (rl-baselines3-zoo, hyperparams/*.yml), CartPole-v1
ZOO = {
    "ppo": {
        "n_envs": 8,
        "n_timesteps": 100_000,
        "kwargs": dict(
            n_steps=32,
            batch_size=256,
            gae_lambda=0.8,
            gamma=0.98,
            n_epochs=20,
            ent_coef=0.0,
            learning_rate="lin_0.001",
            clip_range="lin_0.2",
        ),
    },
    "dqn": {
        "n_envs": 1,
        "n_timesteps": 50_000,
        "kwargs": dict(
            learning_rate=2.3e-3,
            batch_size=64,
            buffer_size=100_000,
            learning_starts=1000,
            gamma=0.99,
            target_update_interval=10,
            train_freq=256,
            gradient_steps=128,
            exploration_fraction=0.16,
            exploration_final_eps=0.04,
            policy_kwargs=dict(net_arch=[256, 256]),
        ),
    },
}


def linear(start: float):
    return lambda progress_remaining: progress_remaining * start  # RL Zoo's lin_<x>


def sb3_evaluate(model) -> float:
    """Mean return of the episodes finished in EVAL_STEPS greedy steps from a fixed seed."""
    import gymnasium

    env = gymnasium.make("CartPole-v1")
    obs, _ = env.reset(seed=EVAL_SEED)
    returns, running = [], 0.0
    for _ in range(EVAL_STEPS):
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(int(action))
        running += reward
        if terminated or truncated:
            returns.append(running)
            running = 0.0
            obs, _ = env.reset()
    env.close()
    return sum(returns) / len(returns) if returns else float("-inf")


def run_sb3(algo: str, seed: int, budget: Optional[int]) -> Reached:
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    class UntilSolved(BaseCallback):
        def _on_training_start(self) -> None:
            self.start, self.paused, self.next_eval, self.reached = time.perf_counter(), 0.0, EVAL_EVERY, {}

        def clock(self) -> float:
            return time.perf_counter() - self.start - self.paused

        def _on_step(self) -> bool:
            buffer = self.model.ep_info_buffer
            if "train" not in self.reached and buffer is not None and len(buffer) >= LAST:
                if sum(info["r"] for info in list(buffer)[-LAST:]) / LAST >= TARGET:
                    self.reached["train"] = (self.num_timesteps, self.clock())
            if "eval" not in self.reached and self.num_timesteps >= self.next_eval:
                self.next_eval += EVAL_EVERY
                now, paused_at = self.clock(), time.perf_counter()
                if sb3_evaluate(self.model) >= TARGET:
                    self.reached["eval"] = (self.num_timesteps, now)
                self.paused += time.perf_counter() - paused_at
            return len(self.reached) < 2

    zoo = ZOO[algo]
    kwargs = {
        k: (linear(float(v[4:])) if isinstance(v, str) and v.startswith("lin_") else v)
        for k, v in zoo["kwargs"].items()
    }
    env = make_vec_env("CartPole-v1", n_envs=zoo["n_envs"], seed=seed)
    model = (PPO if algo == "ppo" else DQN)("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
    callback = UntilSolved()
    model.learn(total_timesteps=budget or zoo["n_timesteps"], callback=callback)
    env.close()
    return {**callback.reached, "end": (model.num_timesteps, callback.clock())}


def run_ours(algo: str, seed: int, budget: Optional[int], env: str = "native") -> Reached:
    overrides = [
        f"experiment=cartpole_{algo}",
        *ENVS[env][1],
        f"seed={seed}",
        f"train.frames={budget or ZOO[algo]['n_timesteps']}",
        "train.stop_at_target=both",
        f"metrics.target_episodes={LAST}",
        f"metrics.target_return={TARGET}",
        f"eval.every={EVAL_EVERY}",
        f"eval.steps={EVAL_STEPS}",
        "checkpoint.every=100000000",
        "progress=none",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_experiment(compose_config(overrides), Path(tmp) / "run")
    target = summary["target_return"]
    return {
        **{k: (target[k]["frames"], target[k]["seconds"]) for k in ("train", "eval") if target[k] is not None},
        "end": (summary["frames"], summary["seconds"]),
    }


def censored_median(runs: list[Reached], criterion: str, index: int) -> tuple[float, bool]:
    """The median over seeds of frames (index 0) or seconds (1) to the target, a seed that never reached it
    counting as its whole run; and whether that median is such a censored value (shown as >=)."""
    values = sorted((r[criterion][index], False) if criterion in r else (r["end"][index], True) for r in runs)
    middle = statistics.median([v for v, _ in values])
    return middle, any(censored and v >= middle for v, censored in values)


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--first-seed", type=int, default=100, help="seeds FIRST.. (the presets were tuned on 0-2)")
    parser.add_argument("--algos", nargs="+", default=["ppo", "dqn"], choices=["ppo", "dqn"])
    parser.add_argument(
        "--frames", type=int, help="frame budget per run (default: RL Zoo's n_timesteps, 100k PPO / 50k DQN)"
    )
    parser.add_argument(
        "--ours-env",
        choices=sorted(ENVS),
        default="native",
        help="the env our side steps (SB3: gymnasium's CartPole-v1)",
    )
    args = parser.parse_args(argv)
    if args.seeds < 1 or (args.frames is not None and args.frames < 1):
        parser.error("--seeds and --frames must be positive")
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print(
            'bench_peers: stable-baselines3 is not installed; run `.venv/bin/pip install -e ".[bench]"`',
            file=sys.stderr,
        )
        sys.exit(2)
    torch.set_num_threads(1)

    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(
        f"## CartPole, time (s) / env steps (k) to 475: train = last {LAST} training episodes' mean, "
        f"eval = greedy evaluation; medians over seeds {seeds.start}-{seeds.stop - 1} (a seed that never reaches "
        f"it counts as its whole run: >=); SB3 steps gymnasium CartPole-v1, ours {ENVS[args.ours_env][0]}\n"
    )
    print("| algorithm | criterion | SB3 + RL Zoo | ours | ours / SB3 (time) | seeds reached (SB3, ours) |")
    print("|---|---|---|---|---|---|")
    for algo in args.algos:
        results = {"sb3": [], "ours": []}
        sides = {
            "sb3": lambda seed: run_sb3(algo, seed, args.frames),
            "ours": lambda seed: run_ours(algo, seed, args.frames, args.ours_env),
        }
        for i, seed in enumerate(seeds):  # interleaved, so both see the same machine load; who goes first alternates
            for name in ("sb3", "ours") if i % 2 == 0 else ("ours", "sb3"):
                reached = sides[name](seed)
                results[name].append(reached)
                shown = (
                    ", ".join(f"{k} {s:.2f} s / {f} steps" for k, (f, s) in sorted(reached.items()) if k != "end")
                    or "not reached"
                )
                print(f"#   {algo} seed {seed} {name}: {shown}", file=sys.stderr, flush=True)
        for criterion in ("train", "eval"):
            cells, times = [], []
            for name in ("sb3", "ours"):
                (t, t_censored), (f, f_censored) = (
                    censored_median(results[name], criterion, 1),
                    censored_median(results[name], criterion, 0),
                )
                times.append(t)
                cells.append(f"{'>=' if t_censored else ''}{t:.2f} s / {'>=' if f_censored else ''}{f / 1000:.1f}k")
            count = ", ".join(f"{sum(criterion in r for r in results[n])}/{args.seeds}" for n in ("sb3", "ours"))
            print(
                f"| {algo} | {criterion} | {cells[0]} | {cells[1]} | {times[1] / times[0]:.2f}x | {count} |", flush=True
            )


if __name__ == "__main__":
    main()
