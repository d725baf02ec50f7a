"""The matched settings of scripts/bench_matched.py: one neutral description per case, which each side
(unified, Stable-Baselines3, the vendored CleanRL loops in scripts/peers/) turns into its own arguments.

Every side steps the same gymnasium env (`env_id`, `n_envs` copies in a sync vector env), with the same
hyperparameters, network (`hidden` layers, `activation`; separate actor and critic networks), batch sizes
and gradient steps per frame. A case's frames: `learning_starts` frames of uniformly random actions
(off-policy only, timed as the random phase), then `frames` frames collected by the policy and learned from.

Neutral keys:
  algo, env_id, n_envs, hidden, activation, lr, gamma, frames
  on-policy (ppo): n_steps (per env per batch), minibatch_size, epochs, gae_lambda, clip, ent_coef, vf_coef,
    max_grad_norm, normalize_advantage
  off-policy (dqn, sac, td3): learning_starts, buffer_size, batch_size, train_freq (env steps per env between
    learning phases), gradient_steps (per learning phase), tau
  dqn: target_update_interval (in env steps, SB3's unit), eps_start, eps_end, eps_frames (linear decay)
  td3: policy_delay, target_noise, noise_clip, exploration_noise (std, action units)
"""

from __future__ import annotations

CASES: dict[str, dict] = {
    "ppo_cartpole": dict(
        algo="ppo",
        env_id="CartPole-v1",
        n_envs=8,
        hidden=[64, 64],
        activation="tanh",
        lr=3e-4,
        gamma=0.99,
        n_steps=32,
        minibatch_size=64,
        epochs=10,
        gae_lambda=0.95,
        clip=0.2,
        ent_coef=0.0,
        vf_coef=0.5,
        max_grad_norm=0.5,
        normalize_advantage=True,
        frames=8 * 32 * 40,
    ),
    "ppo_halfcheetah": dict(
        algo="ppo",
        env_id="HalfCheetah-v5",
        n_envs=1,
        hidden=[64, 64],
        activation="tanh",
        lr=3e-4,
        gamma=0.99,
        n_steps=1024,
        minibatch_size=64,
        epochs=10,
        gae_lambda=0.95,
        clip=0.2,
        ent_coef=0.0,
        vf_coef=0.5,
        max_grad_norm=0.5,
        normalize_advantage=True,
        frames=1024 * 4,
    ),
    "dqn_cartpole": dict(
        algo="dqn",
        env_id="CartPole-v1",
        n_envs=1,
        hidden=[256, 256],
        activation="relu",
        lr=2.3e-3,
        gamma=0.99,
        learning_starts=1024,
        buffer_size=100_000,
        batch_size=64,
        train_freq=256,
        gradient_steps=128,
        tau=1.0,
        target_update_interval=10,
        eps_start=1.0,
        eps_end=0.04,
        eps_frames=8000,
        frames=256 * 16,
    ),
    "sac_halfcheetah": dict(
        algo="sac",
        env_id="HalfCheetah-v5",
        n_envs=1,
        hidden=[256, 256],
        activation="relu",
        lr=3e-4,
        gamma=0.99,
        learning_starts=2000,
        buffer_size=1_000_000,
        batch_size=256,
        train_freq=1,
        gradient_steps=1,
        tau=0.005,
        frames=3000,
    ),
    "td3_halfcheetah": dict(
        algo="td3",
        env_id="HalfCheetah-v5",
        n_envs=1,
        hidden=[400, 300],
        activation="relu",
        lr=1e-3,
        gamma=0.99,
        learning_starts=5000,
        buffer_size=1_000_000,
        batch_size=256,
        train_freq=1,
        gradient_steps=1,
        tau=0.005,
        policy_delay=2,
        target_noise=0.2,
        noise_clip=0.5,
        exploration_noise=0.1,
        frames=3000,
    ),
}

# collection with a policy at N = 1 and 16 copies: the PPO CartPole policy, one gradient step per batch
# (updates are not what these measure; `only` names the phases shown)
for _n, _steps in ((1, 256), (16, 32)):
    CASES[f"collect_cartpole_n{_n}"] = dict(
        CASES["ppo_cartpole"],
        n_envs=_n,
        n_steps=_steps,
        epochs=1,
        minibatch_size=_n * _steps,
        frames=_n * _steps * 16,
        only=["collect"],
    )


def quick(case: dict) -> dict:
    """A smoke-test size of a case: the same settings, a few batches' frames."""
    small = dict(case)
    if "learning_starts" in small:
        small["learning_starts"] = min(small["learning_starts"], 512)
        small["frames"] = max(small["train_freq"] * small["n_envs"] * 2, 64)
    else:
        small["frames"] = small["n_envs"] * small["n_steps"] * 2
    return small


# what every side's run(case, seed) returns: seconds of each phase and the frames in it
PHASES = ("random_frames", "random_s", "frames", "collect_s", "update_s", "loop_s", "updates")
