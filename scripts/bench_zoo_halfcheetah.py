"""RL Zoo's HalfCheetah PPO, normalised and not, with unified (`experiment=halfcheetah_ppo_zoo`) and with
Stable-Baselines3 (PPO + VecNormalize, RL Zoo's hyperparameters) at the same budget, seeds and evaluation.

Each run trains for --frames env steps, then its greedy policy plays --episodes whole episodes on a fresh env
(normalisation statistics frozen, the env's own rewards): the table shows the mean return over seeds and the
training seconds (median), unified's beside SB3's.

    .venv/bin/python scripts/bench_zoo_halfcheetah.py --frames 30000 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
UNIFIED_RUN = Path(sys.executable).with_name("unified-run")
ZOO = dict(  # RL Zoo hyperparams/ppo.yml, HalfCheetah-v3
    n_steps=512,
    batch_size=64,
    gamma=0.98,
    learning_rate=2.0633e-05,
    ent_coef=0.000401762,
    clip_range=0.1,
    n_epochs=20,
    gae_lambda=0.92,
    max_grad_norm=0.8,
    vf_coef=0.58096,
)


def run_ours(frames: int, seed: int, normalize: bool, episodes: int, folder: Path) -> tuple[float, float]:
    run = folder / f"ours_{seed}_{normalize}"
    switch = str(normalize).lower()
    train = [
        "experiment=halfcheetah_ppo_zoo",
        f"seed={seed}",
        f"train.frames={frames}",
        f"env.normalize_obs={switch}",
        f"env.normalize_reward={switch}",
        "eval.every=0",
        "progress=none",
        f"hydra.run.dir={run}",
    ]
    subprocess.run([str(UNIFIED_RUN), *train], check=True, stdout=subprocess.DEVNULL)
    seconds = json.loads((run / "summary.json").read_text())["seconds"]
    evaluated = folder / f"ours_{seed}_{normalize}_eval"
    evaluate = ["mode=eval", f"checkpoint.load={run}", f"eval.episodes={episodes}", "progress=none"]
    subprocess.run([str(UNIFIED_RUN), *evaluate, f"hydra.run.dir={evaluated}"], check=True, stdout=subprocess.DEVNULL)
    return json.loads((evaluated / "summary.json").read_text())["evaluation"]["return_mean"], seconds


def run_sb3(frames: int, seed: int, normalize: bool, episodes: int) -> tuple[float, float]:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    env = make_vec_env("HalfCheetah-v5", n_envs=1, seed=seed)
    if normalize:
        env = VecNormalize(env, gamma=ZOO["gamma"])
    policy_kwargs = dict(
        log_std_init=-2, ortho_init=False, activation_fn=torch.nn.ReLU, net_arch=dict(pi=[256, 256], vf=[256, 256])
    )
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", policy_kwargs=policy_kwargs, verbose=0, **ZOO)
    start = time.perf_counter()
    model.learn(frames)
    seconds = time.perf_counter() - start
    eval_env = make_vec_env("HalfCheetah-v5", n_envs=1, seed=seed + 1000003)
    if normalize:
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False, gamma=ZOO["gamma"])
        eval_env.obs_rms = env.obs_rms
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=episodes, deterministic=True)
    return float(mean), seconds


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=5)
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for normalize in (True, False):
            results = {"unified": [], "SB3": []}
            for seed in args.seeds:
                results["unified"].append(run_ours(args.frames, seed, normalize, args.episodes, Path(tmp)))
                results["SB3"].append(run_sb3(args.frames, seed, normalize, args.episodes))
                print(f"# normalize={normalize} seed={seed}: {results['unified'][-1]} / {results['SB3'][-1]}")
            rows.append((normalize, results))
    print(f"\nHalfCheetah-v5, {args.frames} frames, seeds {args.seeds}, {args.episodes} greedy episodes each")
    print("| normalised | unified return (mean over seeds) | SB3 return | unified seconds (median) | SB3 seconds |")
    print("|---|---|---|---|---|")
    for normalize, results in rows:
        ours, sb3 = results["unified"], results["SB3"]
        print(
            f"| {'yes' if normalize else 'no'} | {statistics.mean(r for r, _ in ours):.1f} "
            f"| {statistics.mean(r for r, _ in sb3):.1f} | {statistics.median(s for _, s in ours):.1f} "
            f"| {statistics.median(s for _, s in sb3):.1f} |"
        )


if __name__ == "__main__":
    main()
