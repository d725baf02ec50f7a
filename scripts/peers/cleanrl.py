"""CleanRL's single-file training loops, vendored as a benchmark peer of scripts/bench_matched.py.

The code is CleanRL's (https://github.com/vwxyzjn/cleanrl, MIT license, see LICENSE-cleanrl beside this
file), copied from commit fe8d8a03c41a7ef5b523e2e354bd01c363e786bb (2026-04-20): cleanrl/ppo.py,
cleanrl/ppo_continuous_action.py, cleanrl/dqn.py, cleanrl/sac_continuous_action.py,
cleanrl/td3_continuous_action.py, and the ReplayBuffer of cleanrl_utils/buffers.py (itself adapted from
stable-baselines3, MIT, notice kept below). It is adapted only as follows:

- each script's `if __name__ == "__main__"` body is a function taking a neutral case of
  scripts/matched_cases.py and a seed instead of tyro `Args`; every hyperparameter comes from the case:
  lr, gamma, n_envs -> num_envs; ppo: n_steps -> num_steps, num_minibatches = batch / minibatch_size,
  epochs -> update_epochs, gae_lambda, clip -> clip_coef, ent_coef, vf_coef, max_grad_norm,
  normalize_advantage -> norm_adv, anneal_lr=False, target_kl=None and clip_vloss=True (CleanRL's
  defaults; a case may set `clip_vloss`); off-policy: learning_starts, buffer_size, batch_size, tau;
  dqn: train_freq -> train_frequency, target_update_interval -> target_network_frequency, eps_start /
  eps_end / eps_frames -> start_e / end_e / the schedule's duration (exploration_fraction *
  total_timesteps), and `gradient_steps` gradient steps at each training step where CleanRL takes one;
  sac: q_lr = policy_lr = lr, policy_frequency = target_network_frequency = 1, autotune on; td3:
  policy_frequency = policy_delay, policy_noise = target_noise, noise_clip, exploration_noise;
- the networks' hidden layers are case["hidden"] with case["activation"] (tanh / relu) instead of the
  hard-coded 64-64 tanh (ppo), 120-84 relu (dqn) and 256-256 relu (sac, td3) layers; initialisation,
  heads and forward passes are CleanRL's;
- ppo.py and ppo_continuous_action.py share one function: their loops are the same line for line but for
  the agent class, the env wrappers and `b_actions.long()` (discrete), which are kept per action space;
- ppo_continuous_action's NormalizeObservation, observation clipping, NormalizeReward and reward clipping
  wrappers are removed (the matched settings normalise nothing); FlattenObservation,
  RecordEpisodeStatistics and ClipAction stay;
- tensorboard, wandb, video capture, model saving / evaluation / upload and the prints are removed: the
  blocks that only logged (episode returns from `final_info`, the SPS / loss scalars) are gone, PPO's
  per-iteration scalars are kept as tensors in a dict (no .item(), no explained variance);
- gymnasium 1.4: the vector envs are built with autoreset_mode=SAME_STEP, the semantics the scripts were
  written for (gymnasium 0.29: the step that ends an episode returns the reset observation and the final
  one in infos), and `infos["final_observation"]` is read under its 1.x name `infos["final_obs"]`;
- torch.set_num_threads(1); the device is the CPU unless case["device"] says otherwise; the episode
  budget is learning_starts + frames (frames rounded up to whole batches: ppo num_envs * num_steps,
  off-policy train_freq); the off-policy loops take n_envs == 1 only (CleanRL's DQN asserts it; its
  SAC / TD3 count one global_step per vector step), and SAC / TD3 train_freq == gradient_steps == 1 only
  (their loops take one gradient step per env step and have neither knob);
- the ReplayBuffer is cleanrl_utils/buffers.py's with BaseBuffer folded in and what these loops never
  reach left out (RolloutBuffer, optimize_memory_usage, Dict spaces, the psutil memory check, extend/reset);
- the passive env checker's one-off warnings about float64 observations (caused by CleanRL's
  `envs.single_observation_space.dtype = np.float32`) are silenced;
- time.perf_counter() timers around the phases, reported as scripts/matched_cases.PHASES: the random
  phase is every env step with global_step < learning_starts (action, env step, buffer add), collection
  every later one, updates everything under CleanRL's training branch (replay sampling or GAE and
  minibatching, losses, backward, optimisers, target updates), and the loop from just after envs.reset
  to the end. `updates` counts gradient steps: PPO minibatch steps, DQN steps, SAC / TD3 critic steps
  (one per training step, with its actor / alpha steps).

What the loops compute is otherwise unchanged, including CleanRL's choices that differ from the other
sides (see the report in run()'s docstring).
"""

from __future__ import annotations

import math
import random
import time
import warnings
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import torch.optim as optim
from gymnasium import spaces
from torch.distributions.categorical import Categorical
from torch.distributions.normal import Normal

ALGOS = {"ppo", "dqn", "sac", "td3"}

_ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}
_FUNCTIONAL = {"tanh": torch.tanh, "relu": F.relu}


def run(case: dict, seed: int) -> dict:
    """Train `case` (scripts/matched_cases.py) with CleanRL's loop; returns the seconds and sizes of its phases.

    Where CleanRL's loops do a different amount of work from the neutral settings:
    - off-policy: CleanRL learns when `global_step > learning_starts`, global_step counting from 0, so the
      first policy step (global_step == learning_starts) takes no gradient step: SAC / TD3 take frames - 1
      training steps, DQN trains at the multiples of train_freq in (learning_starts, learning_starts +
      frames), one phase fewer than SB3 (e.g. 15 instead of 16 for dqn_cartpole);
    - dqn: epsilon-greedy from the first step (there is no separate random phase: with eps_start = 1 a few
      random-phase steps run the Q-network); the target update runs at every env step that is a multiple of
      target_network_frequency after learning_starts (tau-weighted copy, a no-op between learning phases);
    - td3: the actor and target updates happen when global_step % policy_frequency == 0 (env steps, not
      critic updates); sac does `policy_frequency` actor steps every policy_frequency steps (one here) and
      an alpha step (with an extra actor forward pass) after each actor step;
    - ppo: value-loss clipping on (clip_vloss=True); per-minibatch approx_kl / clipfrac computed (.item()).
    """
    torch.set_num_threads(1)
    with warnings.catch_warnings():
        # CleanRL sets envs.single_observation_space.dtype = float32 (sac, td3), which is the sub-env's own
        # space in gymnasium, so its passive env checker warns once about HalfCheetah's float64 observations
        warnings.filterwarnings("ignore", message=".*obs returned by the", category=UserWarning)
        return _run(case, seed)


def _run(case: dict, seed: int) -> dict:
    algo = case["algo"]
    if algo == "ppo":
        return _ppo(case, seed)
    if case["n_envs"] != 1:
        raise NotImplementedError("CleanRL's off-policy loops step one env (its DQN asserts num_envs == 1)")
    if algo == "dqn":
        return _dqn(case, seed)
    if case["train_freq"] != 1 or case["gradient_steps"] != 1:
        raise NotImplementedError("CleanRL's SAC / TD3 take one gradient step per env step")
    if algo == "sac":
        return _sac(case, seed)
    if algo == "td3":
        return _td3(case, seed)
    raise ValueError(f"CleanRL peer has no algo {algo!r} (has {sorted(ALGOS)})")


def _phases(**kw) -> dict:
    return dict(random_frames=0, random_s=0.0, frames=0, collect_s=0.0, update_s=0.0, loop_s=0.0, updates=0) | kw


def _seed(seed: int):
    # TRY NOT TO MODIFY: seeding
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.backends.cudnn.deterministic = True


def _device(case: dict) -> torch.device:
    return torch.device(case.get("device", "cpu"))


def _sync_vector_env(thunks):
    return gym.vector.SyncVectorEnv(thunks, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def _off_policy_total(case: dict) -> tuple[int, int]:
    """(learning_starts, learning_starts + frames), frames rounded up to whole train_freq batches."""
    learning_starts = int(case["learning_starts"])
    per_batch = case["train_freq"] * case["n_envs"]
    frames = math.ceil(case["frames"] / per_batch) * per_batch
    return learning_starts, learning_starts + frames


# ---------------------------------------------------------------------------------------------------------
# cleanrl/ppo.py and cleanrl/ppo_continuous_action.py


def _ppo_make_env(env_id, idx, discrete):
    def thunk():
        env = gym.make(env_id)
        if discrete:  # ppo.py
            env = gym.wrappers.RecordEpisodeStatistics(env)
        else:  # ppo_continuous_action.py, less its normalisation and clipping wrappers
            env = gym.wrappers.FlattenObservation(env)  # deal with dm_control's Dict observation space
            env = gym.wrappers.RecordEpisodeStatistics(env)
            env = gym.wrappers.ClipAction(env)
        return env

    return thunk


def layer_init(layer, std=np.sqrt(2), bias_const=0.0):
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


def _ppo_mlp(n_in, hidden, activation, n_out, out_std):
    layers = []
    for h in hidden:
        layers += [layer_init(nn.Linear(n_in, h)), _ACTIVATIONS[activation]()]
        n_in = h
    return nn.Sequential(*layers, layer_init(nn.Linear(n_in, n_out), std=out_std))


class Agent(nn.Module):
    """ppo.py's Agent (discrete actions)."""

    def __init__(self, envs, hidden, activation):
        super().__init__()
        n_obs = np.array(envs.single_observation_space.shape).prod()
        self.critic = _ppo_mlp(n_obs, hidden, activation, 1, 1.0)
        self.actor = _ppo_mlp(n_obs, hidden, activation, envs.single_action_space.n, 0.01)

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        logits = self.actor(x)
        probs = Categorical(logits=logits)
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action), probs.entropy(), self.critic(x)


class ContinuousAgent(nn.Module):
    """ppo_continuous_action.py's Agent."""

    def __init__(self, envs, hidden, activation):
        super().__init__()
        n_obs = np.array(envs.single_observation_space.shape).prod()
        self.critic = _ppo_mlp(n_obs, hidden, activation, 1, 1.0)
        self.actor_mean = _ppo_mlp(n_obs, hidden, activation, np.prod(envs.single_action_space.shape), 0.01)
        self.actor_logstd = nn.Parameter(torch.zeros(1, np.prod(envs.single_action_space.shape)))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        action_mean = self.actor_mean(x)
        action_logstd = self.actor_logstd.expand_as(action_mean)
        action_std = torch.exp(action_logstd)
        probs = Normal(action_mean, action_std)
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def _ppo(case: dict, seed: int) -> dict:
    c = case
    num_envs, num_steps = c["n_envs"], c["n_steps"]
    learning_rate, gamma, gae_lambda = c["lr"], c["gamma"], c["gae_lambda"]
    update_epochs, norm_adv, clip_coef = c["epochs"], c["normalize_advantage"], c["clip"]
    clip_vloss = c.get("clip_vloss", True)
    ent_coef, vf_coef, max_grad_norm = c["ent_coef"], c["vf_coef"], c["max_grad_norm"]
    target_kl = None
    anneal_lr = False

    batch_size = int(num_envs * num_steps)
    num_minibatches = batch_size // c["minibatch_size"]
    minibatch_size = int(batch_size // num_minibatches)
    num_iterations = math.ceil(c["frames"] / batch_size)

    _seed(seed)
    device = _device(c)

    # env setup
    probe = gym.make(c["env_id"])  # which of the two scripts: ppo.py (Discrete) or ppo_continuous_action.py
    discrete = isinstance(probe.action_space, gym.spaces.Discrete)
    probe.close()
    envs = _sync_vector_env([_ppo_make_env(c["env_id"], i, discrete) for i in range(num_envs)])
    if discrete:
        assert isinstance(envs.single_action_space, gym.spaces.Discrete), "only discrete action space is supported"
        agent = Agent(envs, c["hidden"], c["activation"]).to(device)
    else:
        assert isinstance(envs.single_action_space, gym.spaces.Box), "only continuous action space is supported"
        agent = ContinuousAgent(envs, c["hidden"], c["activation"]).to(device)
    optimizer = optim.Adam(agent.parameters(), lr=learning_rate, eps=1e-5)

    # ALGO Logic: Storage setup
    obs = torch.zeros((num_steps, num_envs) + envs.single_observation_space.shape).to(device)
    actions = torch.zeros((num_steps, num_envs) + envs.single_action_space.shape).to(device)
    logprobs = torch.zeros((num_steps, num_envs)).to(device)
    rewards = torch.zeros((num_steps, num_envs)).to(device)
    dones = torch.zeros((num_steps, num_envs)).to(device)
    values = torch.zeros((num_steps, num_envs)).to(device)

    # TRY NOT TO MODIFY: start the game
    global_step = 0
    next_obs, _ = envs.reset(seed=seed)
    next_obs = torch.Tensor(next_obs).to(device)
    next_done = torch.zeros(num_envs).to(device)

    log: dict[str, Any] = {}
    timing = _phases()
    loop_start = time.perf_counter()
    for iteration in range(1, num_iterations + 1):
        # Annealing the rate if instructed to do so.
        if anneal_lr:
            frac = 1.0 - (iteration - 1.0) / num_iterations
            lrnow = frac * learning_rate
            optimizer.param_groups[0]["lr"] = lrnow

        collect_start = time.perf_counter()
        for step in range(0, num_steps):
            global_step += num_envs
            obs[step] = next_obs
            dones[step] = next_done

            # ALGO LOGIC: action logic
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
                values[step] = value.flatten()
            actions[step] = action
            logprobs[step] = logprob

            # TRY NOT TO MODIFY: execute the game and log data.
            next_obs, reward, terminations, truncations, infos = envs.step(action.cpu().numpy())
            next_done = np.logical_or(terminations, truncations)
            rewards[step] = torch.tensor(reward).to(device).view(-1)
            next_obs, next_done = torch.Tensor(next_obs).to(device), torch.Tensor(next_done).to(device)
        update_start = time.perf_counter()
        timing["collect_s"] += update_start - collect_start

        # bootstrap value if not done
        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards).to(device)
            lastgaelam = 0
            for t in reversed(range(num_steps)):
                if t == num_steps - 1:
                    nextnonterminal = 1.0 - next_done
                    nextvalues = next_value
                else:
                    nextnonterminal = 1.0 - dones[t + 1]
                    nextvalues = values[t + 1]
                delta = rewards[t] + gamma * nextvalues * nextnonterminal - values[t]
                advantages[t] = lastgaelam = delta + gamma * gae_lambda * nextnonterminal * lastgaelam
            returns = advantages + values

        # flatten the batch
        b_obs = obs.reshape((-1,) + envs.single_observation_space.shape)
        b_logprobs = logprobs.reshape(-1)
        b_actions = actions.reshape((-1,) + envs.single_action_space.shape)
        b_advantages = advantages.reshape(-1)
        b_returns = returns.reshape(-1)
        b_values = values.reshape(-1)

        # Optimizing the policy and value network
        b_inds = np.arange(batch_size)
        clipfracs = []
        for epoch in range(update_epochs):
            np.random.shuffle(b_inds)
            for start in range(0, batch_size, minibatch_size):
                end = start + minibatch_size
                mb_inds = b_inds[start:end]

                mb_actions = b_actions.long()[mb_inds] if discrete else b_actions[mb_inds]
                _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb_inds], mb_actions)
                logratio = newlogprob - b_logprobs[mb_inds]
                ratio = logratio.exp()

                with torch.no_grad():
                    # calculate approx_kl http://joschu.net/blog/kl-approx.html
                    old_approx_kl = (-logratio).mean()
                    approx_kl = ((ratio - 1) - logratio).mean()
                    clipfracs += [((ratio - 1.0).abs() > clip_coef).float().mean().item()]

                mb_advantages = b_advantages[mb_inds]
                if norm_adv:
                    mb_advantages = (mb_advantages - mb_advantages.mean()) / (mb_advantages.std() + 1e-8)

                # Policy loss
                pg_loss1 = -mb_advantages * ratio
                pg_loss2 = -mb_advantages * torch.clamp(ratio, 1 - clip_coef, 1 + clip_coef)
                pg_loss = torch.max(pg_loss1, pg_loss2).mean()

                # Value loss
                newvalue = newvalue.view(-1)
                if clip_vloss:
                    v_loss_unclipped = (newvalue - b_returns[mb_inds]) ** 2
                    v_clipped = b_values[mb_inds] + torch.clamp(
                        newvalue - b_values[mb_inds],
                        -clip_coef,
                        clip_coef,
                    )
                    v_loss_clipped = (v_clipped - b_returns[mb_inds]) ** 2
                    v_loss_max = torch.max(v_loss_unclipped, v_loss_clipped)
                    v_loss = 0.5 * v_loss_max.mean()
                else:
                    v_loss = 0.5 * ((newvalue - b_returns[mb_inds]) ** 2).mean()

                entropy_loss = entropy.mean()
                loss = pg_loss - ent_coef * entropy_loss + v_loss * vf_coef

                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), max_grad_norm)
                optimizer.step()
                timing["updates"] += 1

            if target_kl is not None and approx_kl > target_kl:
                break
        timing["update_s"] += time.perf_counter() - update_start

        # (CleanRL's tensorboard scalars, kept as tensors)
        log.update(value_loss=v_loss, policy_loss=pg_loss, entropy=entropy_loss, old_approx_kl=old_approx_kl,
                   approx_kl=approx_kl, clipfrac=clipfracs, global_step=global_step)

    timing["loop_s"] = time.perf_counter() - loop_start
    timing["frames"] = global_step
    envs.close()
    return timing


# ---------------------------------------------------------------------------------------------------------
# cleanrl_utils/buffers.py: ReplayBuffer (RolloutBuffer, unused here, left out)
#
# Copyright notice
#
# This file contains code adapted from stable-baselines3
# (https://github.com/DLR-RM/stable-baselines3/blob/master/stable_baselines3/common/buffers.py)
# licensed under the MIT License.
#
# Copyright (c) 2019-2023 Antonin Raffin, Ashley Hill, Anssi Kanervisto,
# Maximilian Ernestus, Rinu Boney, Pavan Goli, and other contributors
#
# Permission is hereby granted, free of charge, to any person obtaining a copy
# of this software and associated documentation files (the "Software"), to deal
# in the Software without restriction, including without limitation the rights
# to use, copy, modify, merge, publish, distribute, sublicense, and/or sell
# copies of the Software, and to permit persons to whom the Software is
# furnished to do so, subject to the following conditions:
#
# The above copyright notice and this permission notice shall be included in all
# copies or substantial portions of the Software.


class ReplayBufferSamples(NamedTuple):
    observations: torch.Tensor
    actions: torch.Tensor
    next_observations: torch.Tensor
    dones: torch.Tensor
    rewards: torch.Tensor


def get_action_dim(action_space: spaces.Space) -> int:
    if isinstance(action_space, spaces.Box):
        return int(np.prod(action_space.shape))
    elif isinstance(action_space, spaces.Discrete):
        # Action is an int
        return 1
    elif isinstance(action_space, spaces.MultiDiscrete):
        # Number of discrete actions
        return int(len(action_space.nvec))
    elif isinstance(action_space, spaces.MultiBinary):
        return int(action_space.n)
    else:
        raise NotImplementedError(f"{action_space} action space is not supported")


def get_obs_shape(observation_space: spaces.Space):
    if isinstance(observation_space, spaces.Box):
        return observation_space.shape
    elif isinstance(observation_space, spaces.Discrete):
        # Observation is an int
        return (1,)
    elif isinstance(observation_space, spaces.MultiDiscrete):
        # Number of discrete features
        return (int(len(observation_space.nvec)),)
    elif isinstance(observation_space, spaces.MultiBinary):
        # Number of binary features
        return observation_space.shape
    else:
        raise NotImplementedError(f"{observation_space} observation space is not supported")


class ReplayBuffer:
    """CleanRL's (SB3's) ReplayBuffer, BaseBuffer folded in, without optimize_memory_usage and the memory check."""

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: torch.device | str = "cpu",
        n_envs: int = 1,
        handle_timeout_termination: bool = True,
    ):
        self.buffer_size = buffer_size
        self.observation_space = observation_space
        self.action_space = action_space
        self.obs_shape = get_obs_shape(observation_space)
        self.action_dim = get_action_dim(action_space)
        self.pos = 0
        self.full = False
        self.device = torch.device(device)
        self.n_envs = n_envs

        # Adjust buffer size
        self.buffer_size = max(buffer_size // n_envs, 1)

        self.observations = np.zeros((self.buffer_size, self.n_envs, *self.obs_shape), dtype=observation_space.dtype)
        self.next_observations = np.zeros((self.buffer_size, self.n_envs, *self.obs_shape), dtype=observation_space.dtype)
        self.actions = np.zeros(
            (self.buffer_size, self.n_envs, self.action_dim), dtype=self._maybe_cast_dtype(action_space.dtype)
        )
        self.rewards = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.dones = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        # Handle timeouts termination properly if needed
        # see https://github.com/DLR-RM/stable-baselines3/issues/284
        self.handle_timeout_termination = handle_timeout_termination
        self.timeouts = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        # Reshape needed when using multiple envs with discrete observations
        # as numpy cannot broadcast (n_discrete,) to (n_discrete, 1)
        if isinstance(self.observation_space, spaces.Discrete):
            obs = obs.reshape((self.n_envs, *self.obs_shape))
            next_obs = next_obs.reshape((self.n_envs, *self.obs_shape))

        # Reshape to handle multi-dim and discrete action spaces, see GH #970 #1392
        action = action.reshape((self.n_envs, self.action_dim))

        # Copy to avoid modification by reference
        self.observations[self.pos] = np.array(obs)
        self.next_observations[self.pos] = np.array(next_obs)

        self.actions[self.pos] = np.array(action)
        self.rewards[self.pos] = np.array(reward)
        self.dones[self.pos] = np.array(done)

        if self.handle_timeout_termination:
            self.timeouts[self.pos] = np.array([info.get("TimeLimit.truncated", False) for info in infos])

        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def sample(self, batch_size: int) -> ReplayBufferSamples:
        upper_bound = self.buffer_size if self.full else self.pos
        batch_inds = np.random.randint(0, upper_bound, size=batch_size)
        return self._get_samples(batch_inds)

    def _get_samples(self, batch_inds: np.ndarray) -> ReplayBufferSamples:
        # Sample randomly the env idx
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        next_obs = self.next_observations[batch_inds, env_indices, :]

        data = (
            self.observations[batch_inds, env_indices, :],
            self.actions[batch_inds, env_indices, :],
            next_obs,
            # Only use dones that are not due to timeouts
            # deactivated by default (timeouts is initialized as an array of False)
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self.rewards[batch_inds, env_indices].reshape(-1, 1),
        )
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))

    def to_torch(self, array: np.ndarray, copy: bool = True) -> torch.Tensor:
        if copy:
            return torch.tensor(array, device=self.device)
        return torch.as_tensor(array, device=self.device)

    @staticmethod
    def _maybe_cast_dtype(dtype):
        """Cast `np.float64` action datatype to `np.float32`, keep the others dtype unchanged (SB3 GH#1572)."""
        if dtype == np.float64:
            return np.float32
        return dtype


def _off_policy_make_env(env_id, seed, idx):
    def thunk():
        env = gym.make(env_id)
        env = gym.wrappers.RecordEpisodeStatistics(env)
        env.action_space.seed(seed)
        return env

    return thunk


def _linears(n_in, hidden):
    layers = []
    for h in hidden:
        layers.append(nn.Linear(n_in, h))
        n_in = h
    return nn.ModuleList(layers), n_in


# ---------------------------------------------------------------------------------------------------------
# cleanrl/dqn.py


class QNetwork(nn.Module):
    def __init__(self, env, hidden, activation):
        super().__init__()
        layers, n_in = [], np.array(env.single_observation_space.shape).prod()
        for h in hidden:
            layers += [nn.Linear(n_in, h), _ACTIVATIONS[activation]()]
            n_in = h
        self.network = nn.Sequential(*layers, nn.Linear(n_in, env.single_action_space.n))

    def forward(self, x):
        return self.network(x)


def linear_schedule(start_e: float, end_e: float, duration: int, t: int):
    slope = (end_e - start_e) / duration
    return max(slope * t + start_e, end_e)


def _dqn(case: dict, seed: int) -> dict:
    c = case
    num_envs = c["n_envs"]
    learning_starts, total_timesteps = _off_policy_total(c)
    learning_rate, gamma, tau, batch_size = c["lr"], c["gamma"], c["tau"], c["batch_size"]
    target_network_frequency, train_frequency, gradient_steps = c["target_update_interval"], c["train_freq"], c["gradient_steps"]
    start_e, end_e, exploration_duration = c["eps_start"], c["eps_end"], c["eps_frames"]
    assert num_envs == 1, "vectorized envs are not supported at the moment"

    _seed(seed)
    device = _device(c)

    # env setup
    envs = _sync_vector_env([_off_policy_make_env(c["env_id"], seed + i, i) for i in range(num_envs)])
    assert isinstance(envs.single_action_space, gym.spaces.Discrete), "only discrete action space is supported"

    q_network = QNetwork(envs, c["hidden"], c["activation"]).to(device)
    optimizer = optim.Adam(q_network.parameters(), lr=learning_rate)
    target_network = QNetwork(envs, c["hidden"], c["activation"]).to(device)
    target_network.load_state_dict(q_network.state_dict())

    rb = ReplayBuffer(
        c["buffer_size"],
        envs.single_observation_space,
        envs.single_action_space,
        device,
        handle_timeout_termination=False,
    )

    # TRY NOT TO MODIFY: start the game
    obs, _ = envs.reset(seed=seed)
    timing = _phases()
    loop_start = time.perf_counter()
    for global_step in range(total_timesteps):
        step_start = time.perf_counter()
        # ALGO LOGIC: put action logic here
        epsilon = linear_schedule(start_e, end_e, exploration_duration, global_step)
        if random.random() < epsilon:
            actions = np.array([envs.single_action_space.sample() for _ in range(envs.num_envs)])
        else:
            q_values = q_network(torch.Tensor(obs).to(device))
            actions = torch.argmax(q_values, dim=1).cpu().numpy()

        # TRY NOT TO MODIFY: execute the game and log data.
        next_obs, rewards, terminations, truncations, infos = envs.step(actions)

        # TRY NOT TO MODIFY: save data to reply buffer; handle `final_observation`
        real_next_obs = next_obs.copy()
        for idx, trunc in enumerate(truncations):
            if trunc:
                real_next_obs[idx] = infos["final_obs"][idx]
        rb.add(obs, real_next_obs, actions, rewards, terminations, infos)

        # TRY NOT TO MODIFY: CRUCIAL step easy to overlook
        obs = next_obs
        step_end = time.perf_counter()
        if global_step < learning_starts:
            timing["random_s"] += step_end - step_start
        else:
            timing["collect_s"] += step_end - step_start

        # ALGO LOGIC: training.
        if global_step > learning_starts:
            if global_step % train_frequency == 0:
                for _ in range(gradient_steps):
                    data = rb.sample(batch_size)
                    with torch.no_grad():
                        target_max, _ = target_network(data.next_observations).max(dim=1)
                        td_target = data.rewards.flatten() + gamma * target_max * (1 - data.dones.flatten())
                    old_val = q_network(data.observations).gather(1, data.actions).squeeze()
                    loss = F.mse_loss(td_target, old_val)

                    # optimize the model
                    optimizer.zero_grad()
                    loss.backward()
                    optimizer.step()
                    timing["updates"] += 1

            # update target network
            if global_step % target_network_frequency == 0:
                for target_network_param, q_network_param in zip(target_network.parameters(), q_network.parameters()):
                    target_network_param.data.copy_(
                        tau * q_network_param.data + (1.0 - tau) * target_network_param.data
                    )
            timing["update_s"] += time.perf_counter() - step_end

    timing["loop_s"] = time.perf_counter() - loop_start
    timing["random_frames"] = learning_starts * num_envs
    timing["frames"] = (total_timesteps - learning_starts) * num_envs
    envs.close()
    return timing


# ---------------------------------------------------------------------------------------------------------
# cleanrl/sac_continuous_action.py


class SoftQNetwork(nn.Module):
    def __init__(self, env, hidden, activation):
        super().__init__()
        n_in = np.array(env.single_observation_space.shape).prod() + np.prod(env.single_action_space.shape)
        self.fcs, n_in = _linears(n_in, hidden)
        self.fc_out = nn.Linear(n_in, 1)
        self.act = _FUNCTIONAL[activation]

    def forward(self, x, a):
        x = torch.cat([x, a], 1)
        for fc in self.fcs:
            x = self.act(fc(x))
        x = self.fc_out(x)
        return x


LOG_STD_MAX = 2
LOG_STD_MIN = -5


class Actor(nn.Module):
    def __init__(self, env, hidden, activation):
        super().__init__()
        self.fcs, n_in = _linears(np.array(env.single_observation_space.shape).prod(), hidden)
        self.fc_mean = nn.Linear(n_in, np.prod(env.single_action_space.shape))
        self.fc_logstd = nn.Linear(n_in, np.prod(env.single_action_space.shape))
        self.act = _FUNCTIONAL[activation]
        # action rescaling
        self.register_buffer(
            "action_scale",
            torch.tensor(
                (env.single_action_space.high - env.single_action_space.low) / 2.0,
                dtype=torch.float32,
            ),
        )
        self.register_buffer(
            "action_bias",
            torch.tensor(
                (env.single_action_space.high + env.single_action_space.low) / 2.0,
                dtype=torch.float32,
            ),
        )

    def forward(self, x):
        for fc in self.fcs:
            x = self.act(fc(x))
        mean = self.fc_mean(x)
        log_std = self.fc_logstd(x)
        log_std = torch.tanh(log_std)
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1)  # From SpinUp / Denis Yarats

        return mean, log_std

    def get_action(self, x):
        mean, log_std = self(x)
        std = log_std.exp()
        normal = torch.distributions.Normal(mean, std)
        x_t = normal.rsample()  # for reparameterization trick (mean + std * N(0,1))
        y_t = torch.tanh(x_t)
        action = y_t * self.action_scale + self.action_bias
        log_prob = normal.log_prob(x_t)
        # Enforcing Action Bound
        log_prob -= torch.log(self.action_scale * (1 - y_t.pow(2)) + 1e-6)
        log_prob = log_prob.sum(1, keepdim=True)
        mean = torch.tanh(mean) * self.action_scale + self.action_bias
        return action, log_prob, mean


def _sac(case: dict, seed: int) -> dict:
    c = case
    num_envs = c["n_envs"]
    learning_starts, total_timesteps = _off_policy_total(c)
    q_lr = policy_lr = c["lr"]
    gamma, tau, batch_size = c["gamma"], c["tau"], c["batch_size"]
    policy_frequency = 1
    target_network_frequency = 1
    autotune = True
    alpha = 0.2

    _seed(seed)
    device = _device(c)

    # env setup
    envs = _sync_vector_env([_off_policy_make_env(c["env_id"], seed + i, i) for i in range(num_envs)])
    assert isinstance(envs.single_action_space, gym.spaces.Box), "only continuous action space is supported"

    hidden, activation = c["hidden"], c["activation"]
    actor = Actor(envs, hidden, activation).to(device)
    qf1 = SoftQNetwork(envs, hidden, activation).to(device)
    qf2 = SoftQNetwork(envs, hidden, activation).to(device)
    qf1_target = SoftQNetwork(envs, hidden, activation).to(device)
    qf2_target = SoftQNetwork(envs, hidden, activation).to(device)
    qf1_target.load_state_dict(qf1.state_dict())
    qf2_target.load_state_dict(qf2.state_dict())
    q_optimizer = optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=q_lr)
    actor_optimizer = optim.Adam(list(actor.parameters()), lr=policy_lr)

    # Automatic entropy tuning
    if autotune:
        target_entropy = -torch.prod(torch.Tensor(envs.single_action_space.shape).to(device)).item()
        log_alpha = torch.zeros(1, requires_grad=True, device=device)
        alpha = log_alpha.exp().item()
        a_optimizer = optim.Adam([log_alpha], lr=q_lr)

    envs.single_observation_space.dtype = np.float32
    rb = ReplayBuffer(
        c["buffer_size"],
        envs.single_observation_space,
        envs.single_action_space,
        device,
        n_envs=num_envs,
        handle_timeout_termination=False,
    )

    # TRY NOT TO MODIFY: start the game
    obs, _ = envs.reset(seed=seed)
    timing = _phases()
    loop_start = time.perf_counter()
    for global_step in range(total_timesteps):
        step_start = time.perf_counter()
        # ALGO LOGIC: put action logic here
        if global_step < learning_starts:
            actions = np.array([envs.single_action_space.sample() for _ in range(envs.num_envs)])
        else:
            actions, _, _ = actor.get_action(torch.Tensor(obs).to(device))
            actions = actions.detach().cpu().numpy()

        # TRY NOT TO MODIFY: execute the game and log data.
        next_obs, rewards, terminations, truncations, infos = envs.step(actions)

        # TRY NOT TO MODIFY: save data to reply buffer; handle `final_observation`
        real_next_obs = next_obs.copy()
        for idx, trunc in enumerate(truncations):
            if trunc:
                real_next_obs[idx] = infos["final_obs"][idx]
        rb.add(obs, real_next_obs, actions, rewards, terminations, infos)

        # TRY NOT TO MODIFY: CRUCIAL step easy to overlook
        obs = next_obs
        step_end = time.perf_counter()
        if global_step < learning_starts:
            timing["random_s"] += step_end - step_start
        else:
            timing["collect_s"] += step_end - step_start

        # ALGO LOGIC: training.
        if global_step > learning_starts:
            data = rb.sample(batch_size)
            with torch.no_grad():
                next_state_actions, next_state_log_pi, _ = actor.get_action(data.next_observations)
                qf1_next_target = qf1_target(data.next_observations, next_state_actions)
                qf2_next_target = qf2_target(data.next_observations, next_state_actions)
                min_qf_next_target = torch.min(qf1_next_target, qf2_next_target) - alpha * next_state_log_pi
                next_q_value = data.rewards.flatten() + (1 - data.dones.flatten()) * gamma * (min_qf_next_target).view(-1)

            qf1_a_values = qf1(data.observations, data.actions).view(-1)
            qf2_a_values = qf2(data.observations, data.actions).view(-1)
            qf1_loss = F.mse_loss(qf1_a_values, next_q_value)
            qf2_loss = F.mse_loss(qf2_a_values, next_q_value)
            qf_loss = qf1_loss + qf2_loss

            # optimize the model
            q_optimizer.zero_grad()
            qf_loss.backward()
            q_optimizer.step()
            timing["updates"] += 1

            if global_step % policy_frequency == 0:  # TD 3 Delayed update support
                for _ in range(policy_frequency):  # compensate for the delay by doing 'actor_update_interval' instead of 1
                    pi, log_pi, _ = actor.get_action(data.observations)
                    qf1_pi = qf1(data.observations, pi)
                    qf2_pi = qf2(data.observations, pi)
                    min_qf_pi = torch.min(qf1_pi, qf2_pi)
                    actor_loss = ((alpha * log_pi) - min_qf_pi).mean()

                    actor_optimizer.zero_grad()
                    actor_loss.backward()
                    actor_optimizer.step()

                    if autotune:
                        with torch.no_grad():
                            _, log_pi, _ = actor.get_action(data.observations)
                        alpha_loss = (-log_alpha.exp() * (log_pi + target_entropy)).mean()

                        a_optimizer.zero_grad()
                        alpha_loss.backward()
                        a_optimizer.step()
                        alpha = log_alpha.exp().item()

            # update the target networks
            if global_step % target_network_frequency == 0:
                for param, target_param in zip(qf1.parameters(), qf1_target.parameters()):
                    target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)
                for param, target_param in zip(qf2.parameters(), qf2_target.parameters()):
                    target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)
            timing["update_s"] += time.perf_counter() - step_end

    timing["loop_s"] = time.perf_counter() - loop_start
    timing["random_frames"] = learning_starts * num_envs
    timing["frames"] = (total_timesteps - learning_starts) * num_envs
    envs.close()
    return timing


# ---------------------------------------------------------------------------------------------------------
# cleanrl/td3_continuous_action.py


class TD3QNetwork(nn.Module):
    """td3_continuous_action.py's QNetwork."""

    def __init__(self, env, hidden, activation):
        super().__init__()
        n_in = np.array(env.single_observation_space.shape).prod() + np.prod(env.single_action_space.shape)
        self.fcs, n_in = _linears(n_in, hidden)
        self.fc_out = nn.Linear(n_in, 1)
        self.act = _FUNCTIONAL[activation]

    def forward(self, x, a):
        x = torch.cat([x, a], 1)
        for fc in self.fcs:
            x = self.act(fc(x))
        x = self.fc_out(x)
        return x


class TD3Actor(nn.Module):
    """td3_continuous_action.py's Actor."""

    def __init__(self, env, hidden, activation):
        super().__init__()
        self.fcs, n_in = _linears(np.array(env.single_observation_space.shape).prod(), hidden)
        self.fc_mu = nn.Linear(n_in, np.prod(env.single_action_space.shape))
        self.act = _FUNCTIONAL[activation]
        # action rescaling
        self.register_buffer(
            "action_scale",
            torch.tensor(
                (env.single_action_space.high - env.single_action_space.low) / 2.0,
                dtype=torch.float32,
            ),
        )
        self.register_buffer(
            "action_bias",
            torch.tensor(
                (env.single_action_space.high + env.single_action_space.low) / 2.0,
                dtype=torch.float32,
            ),
        )

    def forward(self, x):
        for fc in self.fcs:
            x = self.act(fc(x))
        x = torch.tanh(self.fc_mu(x))
        return x * self.action_scale + self.action_bias


def _td3(case: dict, seed: int) -> dict:
    c = case
    num_envs = c["n_envs"]
    learning_starts, total_timesteps = _off_policy_total(c)
    learning_rate, gamma, tau, batch_size = c["lr"], c["gamma"], c["tau"], c["batch_size"]
    policy_noise, exploration_noise, noise_clip = c["target_noise"], c["exploration_noise"], c["noise_clip"]
    policy_frequency = c["policy_delay"]

    _seed(seed)
    device = _device(c)

    # env setup
    envs = _sync_vector_env([_off_policy_make_env(c["env_id"], seed + i, i) for i in range(num_envs)])
    assert isinstance(envs.single_action_space, gym.spaces.Box), "only continuous action space is supported"

    hidden, activation = c["hidden"], c["activation"]
    actor = TD3Actor(envs, hidden, activation).to(device)
    qf1 = TD3QNetwork(envs, hidden, activation).to(device)
    qf2 = TD3QNetwork(envs, hidden, activation).to(device)
    qf1_target = TD3QNetwork(envs, hidden, activation).to(device)
    qf2_target = TD3QNetwork(envs, hidden, activation).to(device)
    target_actor = TD3Actor(envs, hidden, activation).to(device)
    target_actor.load_state_dict(actor.state_dict())
    qf1_target.load_state_dict(qf1.state_dict())
    qf2_target.load_state_dict(qf2.state_dict())
    q_optimizer = optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=learning_rate)
    actor_optimizer = optim.Adam(list(actor.parameters()), lr=learning_rate)

    envs.single_observation_space.dtype = np.float32
    rb = ReplayBuffer(
        c["buffer_size"],
        envs.single_observation_space,
        envs.single_action_space,
        device,
        n_envs=num_envs,
        handle_timeout_termination=False,
    )

    # TRY NOT TO MODIFY: start the game
    obs, _ = envs.reset(seed=seed)
    timing = _phases()
    loop_start = time.perf_counter()
    for global_step in range(total_timesteps):
        step_start = time.perf_counter()
        # ALGO LOGIC: put action logic here
        if global_step < learning_starts:
            actions = np.array([envs.single_action_space.sample() for _ in range(envs.num_envs)])
        else:
            with torch.no_grad():
                actions = actor(torch.Tensor(obs).to(device))
                actions += torch.normal(0, actor.action_scale * exploration_noise)
                actions = actions.cpu().numpy().clip(envs.single_action_space.low, envs.single_action_space.high)

        # TRY NOT TO MODIFY: execute the game and log data.
        next_obs, rewards, terminations, truncations, infos = envs.step(actions)

        # TRY NOT TO MODIFY: save data to reply buffer; handle `final_observation`
        real_next_obs = next_obs.copy()
        for idx, trunc in enumerate(truncations):
            if trunc:
                real_next_obs[idx] = infos["final_obs"][idx]
        rb.add(obs, real_next_obs, actions, rewards, terminations, infos)

        # TRY NOT TO MODIFY: CRUCIAL step easy to overlook
        obs = next_obs
        step_end = time.perf_counter()
        if global_step < learning_starts:
            timing["random_s"] += step_end - step_start
        else:
            timing["collect_s"] += step_end - step_start

        # ALGO LOGIC: training.
        if global_step > learning_starts:
            data = rb.sample(batch_size)
            with torch.no_grad():
                clipped_noise = (torch.randn_like(data.actions, device=device) * policy_noise).clamp(
                    -noise_clip, noise_clip
                ) * target_actor.action_scale

                next_state_actions = (target_actor(data.next_observations) + clipped_noise).clamp(
                    envs.single_action_space.low[0], envs.single_action_space.high[0]
                )
                qf1_next_target = qf1_target(data.next_observations, next_state_actions)
                qf2_next_target = qf2_target(data.next_observations, next_state_actions)
                min_qf_next_target = torch.min(qf1_next_target, qf2_next_target)
                next_q_value = data.rewards.flatten() + (1 - data.dones.flatten()) * gamma * (min_qf_next_target).view(-1)

            qf1_a_values = qf1(data.observations, data.actions).view(-1)
            qf2_a_values = qf2(data.observations, data.actions).view(-1)
            qf1_loss = F.mse_loss(qf1_a_values, next_q_value)
            qf2_loss = F.mse_loss(qf2_a_values, next_q_value)
            qf_loss = qf1_loss + qf2_loss

            # optimize the model
            q_optimizer.zero_grad()
            qf_loss.backward()
            q_optimizer.step()
            timing["updates"] += 1

            if global_step % policy_frequency == 0:
                actor_loss = -qf1(data.observations, actor(data.observations)).mean()
                actor_optimizer.zero_grad()
                actor_loss.backward()
                actor_optimizer.step()

                # update the target network
                for param, target_param in zip(actor.parameters(), target_actor.parameters()):
                    target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)
                for param, target_param in zip(qf1.parameters(), qf1_target.parameters()):
                    target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)
                for param, target_param in zip(qf2.parameters(), qf2_target.parameters()):
                    target_param.data.copy_(tau * param.data + (1 - tau) * target_param.data)
            timing["update_s"] += time.perf_counter() - step_end

    timing["loop_s"] = time.perf_counter() - loop_start
    timing["random_frames"] = learning_starts * num_envs
    timing["frames"] = (total_timesteps - learning_starts) * num_envs
    envs.close()
    return timing
