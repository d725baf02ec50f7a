"""SAC + hindsight experience replay with unified (`experiment=fetchreach_sac_her`, `fetchpush_sac_her`) and with
Stable-Baselines3 (SAC + HerReplayBuffer) at matched settings: the success rate against frames and against
training seconds, over seeds.

Both sides: one env copy, one gradient step per env step after the same random frames, the preset's learning
rate, batch, gamma, tau, buffer and [hidden] ReLU networks, HER future with k goals; no observation
normalisation on either side (SB3's VecNormalize normalises the goals too, ours only "observation": not
matched). Every --every frames the greedy policy plays --episodes whole episodes on a separate env (outside
the training clock on both sides); the success rate is is_success at each episode's last step.

    .venv/bin/python scripts/bench_her_sb3.py --task fetchreach --frames 10000 --every 1000 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

UNIFIED_RUN = Path(sys.executable).with_name("unified-run")
# the presets' values (conf/experiment/*_sac_her.yaml), which SB3 gets too
TASKS = {
    "fetchreach": dict(
        preset="fetchreach_sac_her",
        env_id="FetchReach-v4",
        learning_rate=1e-3,
        batch_size=256,
        gamma=0.95,
        tau=0.005,
        learning_starts=1000,
        hidden=[64, 64],
    ),
    "fetchpush": dict(
        preset="fetchpush_sac_her",
        env_id="FetchPush-v4",
        learning_rate=1e-3,
        batch_size=2048,
        gamma=0.95,
        tau=0.05,
        learning_starts=1000,
        hidden=[512, 512, 512],
    ),
}
HER_K = 4


def run_ours(task: dict, frames: int, every: int, episodes: int, seed: int, folder: Path) -> list[tuple]:
    """(frames, training seconds, success rate) of each evaluation."""
    run = folder / f"ours_{task['preset']}_{seed}"
    overrides = [
        f"experiment={task['preset']}",
        f"seed={seed}",
        f"train.frames={frames}",
        f"eval.every={every}",
        f"eval.episodes={episodes}",
        "env.normalize_obs=false",
        "threads=1",
        "progress=none",
        f"hydra.run.dir={run}",
    ]
    subprocess.run([str(UNIFIED_RUN), *overrides], check=True, stdout=subprocess.DEVNULL)
    with open(run / "eval.csv") as fh:
        return [(int(r["frames"]), float(r["seconds"]), float(r["success_rate"])) for r in csv.DictReader(fh)]


def run_sb3(task: dict, frames: int, every: int, episodes: int, seed: int) -> list[tuple]:
    import gymnasium
    import gymnasium_robotics
    import torch
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback

    gymnasium.register_envs(gymnasium_robotics)
    torch.set_num_threads(1)
    env = gymnasium.make(task["env_id"])
    eval_env = gymnasium.make(task["env_id"])
    eval_env.reset(seed=seed + 1_000_003)
    rows: list[tuple] = []

    class Evaluate(BaseCallback):
        """Every `every` frames: `episodes` greedy episodes, off the training clock."""

        def __init__(self):
            super().__init__()
            self.training_seconds, self.started = 0.0, time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps % every == 0:
                self.training_seconds += time.perf_counter() - self.started
                successes = []
                for _ in range(episodes):
                    obs, _ = eval_env.reset()
                    done, info = False, {}
                    while not done:
                        action, _ = self.model.predict(obs, deterministic=True)
                        obs, _, terminated, truncated, info = eval_env.step(action)
                        done = terminated or truncated
                    successes.append(float(info.get("is_success", 0.0)))
                rows.append((self.num_timesteps, self.training_seconds, statistics.mean(successes)))
                self.started = time.perf_counter()
            return True

    model = SAC(
        "MultiInputPolicy",
        env,
        learning_rate=task["learning_rate"],
        buffer_size=1_000_000,
        learning_starts=task["learning_starts"],
        batch_size=task["batch_size"],
        tau=task["tau"],
        gamma=task["gamma"],
        train_freq=1,
        gradient_steps=1,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=HER_K, goal_selection_strategy="future"),
        policy_kwargs=dict(net_arch=task["hidden"], activation_fn=torch.nn.ReLU),
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(frames, callback=Evaluate())
    return rows


def first_reaching(rows: list[tuple], target: float):
    """(frames, seconds) of the first evaluation at or above `target`, else None."""
    return next(((f, s) for f, s, rate in rows if rate >= target), None)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=sorted(TASKS), default="fetchreach")
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--every", type=int, default=1_000)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--target", type=float, default=0.9)
    args = parser.parse_args(argv)
    task = TASKS[args.task]
    curves = {"unified": [], "SB3": []}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            curves["unified"].append(run_ours(task, args.frames, args.every, args.episodes, seed, Path(tmp)))
            curves["SB3"].append(run_sb3(task, args.frames, args.every, args.episodes, seed))
            print(f"# seed {seed}: unified {curves['unified'][-1]}", flush=True)
            print(f"# seed {seed}: SB3     {curves['SB3'][-1]}", flush=True)
    print(f"\n{task['env_id']}, SAC + HER (future, k={HER_K}), {args.frames} frames, seeds {args.seeds}, ")
    print(f"{args.episodes} greedy episodes every {args.every} frames")
    print("| frames | unified success (mean over seeds) | SB3 success | unified seconds (median) | SB3 seconds |")
    print("|---|---|---|---|---|")
    points = sorted({f for rows in curves["unified"] + curves["SB3"] for f, _, _ in rows})
    for frames in points:
        cells = []
        for side in ("unified", "SB3"):
            at = [r for rows in curves[side] for r in rows if r[0] == frames]
            cells.append((statistics.mean(r[2] for r in at), statistics.median(r[1] for r in at)) if at else None)
        shown = [f"{c[0]:.2f}" if c else "-" for c in cells] + [f"{c[1]:.1f}" if c else "-" for c in cells]
        print(f"| {frames} | " + " | ".join(shown) + " |")
    for side in ("unified", "SB3"):
        reached = [first_reaching(rows, args.target) for rows in curves[side]]
        text = ", ".join("not reached" if r is None else f"{r[0]} frames / {r[1]:.1f} s" for r in reached)
        print(f"{side}: first success >= {args.target} per seed: {text}")


if __name__ == "__main__":
    main()
