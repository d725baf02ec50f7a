"""RL Zoo's Atari PPO with unified (`experiment=atari_ppo`) and with Stable-Baselines3 (make_atari_env +
VecFrameStack, the same hyperparameters) at the same budget, seeds, game and protocol, on this machine.

Both: ALE/<game>-v5 on frameskip=1 with sticky actions 0.25, noop reset 30, frame skip 4 (max-pooled), 84x84
grayscale, frame stack 4, episodic life and sign-clipped rewards for training; 8 envs, n_steps 128, 4 epochs,
batch 256, lr 2.5e-4, clip 0.1 (both constant: unified's PPO has no linear schedule, so SB3's is switched off
too), ent 0.01, vf 0.5, one torch thread. Game scores are whole games, unclipped: during training (unified's
updates.csv episode_return, SB3's Monitor below its AtariWrapper) by frames and by training seconds, and at the
end --episodes greedy games on a fresh env without episodic life or clipping.

    .venv/bin/python scripts/bench_atari_sb3.py --game Pong --frames 8192 --seeds 0 1 2 --episodes 2
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

UNIFIED_RUN = Path(sys.executable).with_name("unified-run")
ZOO = dict(  # RL Zoo hyperparams/ppo.yml, atari (lin_ schedules as constants, see above)
    n_steps=128,
    n_epochs=4,
    batch_size=256,
    learning_rate=2.5e-4,
    clip_range=0.1,
    vf_coef=0.5,
    ent_coef=0.01,
    gamma=0.99,
    gae_lambda=0.95,
    max_grad_norm=0.5,
)
N_ENVS = 8
PARTS = 2  # the training curve: mean game score of the games ended in each of this many parts of the budget


def curve(games: list[tuple[int, float, float]], frames: int) -> list[tuple[int, float, float | None]]:
    """(frames, seconds, score) of ended games -> per part of the budget: (frames at its end, seconds then, mean)."""
    out = []
    for part in range(1, PARTS + 1):
        end = frames * part // PARTS
        inside = [g for g in games if frames * (part - 1) // PARTS < g[0] <= end]
        seconds = max((s for f, s, _ in games if f <= end), default=None)
        out.append((end, seconds, statistics.mean(r for _, _, r in inside) if inside else None))
    return out


def run_ours(game: str, frames: int, seed: int, episodes: int, folder: Path, backend: str) -> dict:
    run = folder / f"ours_{seed}"
    train = [
        "experiment=atari_ppo",
        f"env.game={game}",
        f"env.backend={backend}",
        f"seed={seed}",
        f"train.frames={frames}",
        "eval.every=0",
        "checkpoint.every_seconds=null",
        "progress=none",
        f"hydra.run.dir={run}",
    ]
    subprocess.run([str(UNIFIED_RUN), *train], check=True, stdout=subprocess.DEVNULL)
    seconds = json.loads((run / "summary.json").read_text())["seconds"]
    with open(run / "updates.csv") as f:
        rows = [r for r in csv.DictReader(f) if r.get("episode_return")]
    games = [(int(r["frames"]), float(r["seconds"]), float(r["episode_return"])) for r in rows]
    evaluated = folder / f"ours_{seed}_eval"
    evaluate = ["mode=eval", f"checkpoint.load={run}", f"eval.episodes={episodes}", "progress=none"]
    subprocess.run([str(UNIFIED_RUN), *evaluate, f"hydra.run.dir={evaluated}"], check=True, stdout=subprocess.DEVNULL)
    score = json.loads((evaluated / "summary.json").read_text())["evaluation"]["return_mean"]
    return {"seconds": seconds, "curve": curve(games, frames), "eval": score}


def run_sb3(game: str, frames: int, seed: int, episodes: int) -> dict:
    import ale_py
    import gymnasium
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_atari_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecFrameStack

    gymnasium.register_envs(ale_py)
    torch.set_num_threads(1)
    base = {"frameskip": 1, "repeat_action_probability": 0.25, "full_action_space": False}
    env = VecFrameStack(make_atari_env(f"ALE/{game}-v5", n_envs=N_ENVS, seed=seed, env_kwargs=base), 4)
    games: list[tuple[int, float, float]] = []

    class Games(BaseCallback):
        """Each whole game's score (Monitor's "episode", below the AtariWrapper) with the frames and seconds."""

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    games.append((self.num_timesteps, time.perf_counter() - start, float(info["episode"]["r"])))
            return True

    model = PPO("CnnPolicy", env, seed=seed, device="cpu", verbose=0, **ZOO)
    start = time.perf_counter()
    model.learn(frames, callback=Games())
    seconds = time.perf_counter() - start
    whole_games = {"terminal_on_life_loss": False, "clip_reward": False}
    eval_env = make_atari_env(
        f"ALE/{game}-v5", n_envs=1, seed=seed + 1_000_003, env_kwargs=base, wrapper_kwargs=whole_games
    )
    score, _ = evaluate_policy(model, VecFrameStack(eval_env, 4), n_eval_episodes=episodes, deterministic=True)
    return {"seconds": seconds, "curve": curve(games, frames), "eval": float(score)}


def _mean(values) -> str:
    values = [v for v in values if v is not None]
    return f"{statistics.mean(values):.1f}" if values else "-"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="Pong")
    parser.add_argument("--frames", type=int, default=8192)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument(
        "--backend", default="gymnasium", help="unified's env.backend (gymnasium: the same wrappers as SB3's)"
    )
    args = parser.parse_args(argv)
    results = {"unified": [], "SB3": []}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            results["unified"].append(run_ours(args.game, args.frames, seed, args.episodes, Path(tmp), args.backend))
            results["SB3"].append(run_sb3(args.game, args.frames, seed, args.episodes))
            print(f"# seed={seed}: {results['unified'][-1]} / {results['SB3'][-1]}", flush=True)
    print(
        f"\n{args.game} PPO (RL Zoo's atari settings), {args.frames} frames (agent steps), seeds {args.seeds}, "
        f"unified env.backend={args.backend}; "
        f"scores of whole games, unclipped; greedy: {args.episodes} games per seed"
    )
    print(
        "| library | frames | seconds at the last game ended by then (median) | training game score (mean over seeds) |"
    )
    print("|---|---|---|---|")
    for library, runs in results.items():
        for part in range(PARTS):
            end = runs[0]["curve"][part][0]
            seconds = [r["curve"][part][1] for r in runs if r["curve"][part][1] is not None]
            shown = f"{statistics.median(seconds):.0f}" if seconds else "-"
            print(f"| {library} | {end} | {shown} | {_mean(r['curve'][part][2] for r in runs)} |")
    print("\n| library | greedy game score at the end (mean over seeds) | training seconds (median) |")
    print("|---|---|---|")
    for library, runs in results.items():
        print(f"| {library} | {_mean(r['eval'] for r in runs)} | {statistics.median(r['seconds'] for r in runs):.0f} |")


if __name__ == "__main__":
    main()
