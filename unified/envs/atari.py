"""Atari 2600 games (`env=atari env.game=Pong`) with the standard protocol (Machado et al. 2018, as SB3 wraps it).

Per game copy, on ale-py's `ALE/<game>-v5` with `frameskip=1`:

- gymnasium's `AtariPreprocessing`: 1-`noop_max` (30) no-ops at reset, frame skip 4 with the max over the last two
  frames, 84x84 grayscale (cv2 INTER_AREA);
- `EpisodicLife` (hand-written: gymnasium has none) ends an episode at a life loss for training only; the game goes
  on from its next life, and `info["game_over"]` says whether the whole game ended;
- `FireReset` (hand-written: gymnasium has none) presses FIRE after each reset in games that need it (Breakout, ...);
- sticky actions as v5 defines them (`env.sticky_actions=0.25`; 0 is the v4 "NoFrameskip" protocol);
- frame stack 4: `env.frame_stack` (TorchRL's CatFrames, as for every env; DQN then stores each frame once).

`AtariVectorEnv` clips rewards to their sign for training only and keeps the game's own reward under RAW_REWARD
and the whole game's end under GAME_OVER, which the metrics read: training returns are unclipped scores of whole
games. An env built for evaluation, records and replays (`make_env(training=False)`) has neither episodic life
nor clipping, so its reward and done are the game's own.

`env.backend=envpool` runs the same protocol in envpool's C++ (TorchRL's MultiThreadedEnvWrapper); see
docs/envs.md for where it pays.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from functools import partial
from typing import Optional

import gymnasium
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from unified.common.errors import UserError, short
from unified.config.settings import at_least, positive, unit_interval
from unified.envs.base import ENVS, GAME_OVER, EnvConfig, ImageSceneSpec
from unified.envs.gym import VectorGymEnv, make_vector_env, register_ale_envs
from unified.envs.normalization import RAW_REWARD

BACKENDS = ("gymnasium", "envpool")
LIST_GAMES = (
    'python -c "import gymnasium, ale_py; gymnasium.register_envs(ale_py); '
    "print(sorted(i[4:-3] for i in gymnasium.registry if i.startswith('ALE/') and i.endswith('-v5')))\""
)


@dataclass
class AtariConfig(EnvConfig):
    name: str = "atari"
    adapter: str = "atari"
    game: str = "Pong"  # an ALE game as gymnasium names it: Pong, Breakout, SpaceInvaders, ...
    backend: str = "gymnasium"  # gymnasium (a sync vector env) | envpool (C++ threads)
    sticky_actions: float = unit_interval(0.25)  # repeat the previous action with this probability (v5); 0: v4
    noop_max: int = at_least(0, 30, high=1000)  # up to this many no-op frames at reset
    frame_skip: int = positive(4, high=64)  # emulator frames per action (max-pooled over the last two)
    image_size: int = positive(84, high=1024)  # height and width of the grayscale frame
    episodic_life: bool = True  # training only: a life loss ends the learner's episode (not the game)
    clip_rewards: bool = True  # training only: rewards clipped to their sign; metrics read the game's own
    fire_reset: bool = True  # press FIRE after reset in games whose action set has it
    full_action_space: bool = False  # all 18 actions instead of the game's minimal set
    max_frames: int = positive(108_000, high=10**9)  # emulator frames per game (v5's 108k: 30 minutes)


# ------------------------------------------------------------------ gymnasium wrappers (one game copy)
class EpisodicLife(gymnasium.Wrapper):
    """A life loss ends the episode (terminated) while lives remain; the reset that follows steps one no-op
    instead of restarting the game (as baselines' / SB3's EpisodicLifeEnv; any other reset restarts it).
    `info["game_over"]`: the game itself ended. `enabled = False` (evaluation) passes the game's episodes through."""

    def __init__(self, env: gymnasium.Env, enabled: bool = True):
        super().__init__(env)
        self.enabled = enabled
        self.lives = 0
        self.life_lost = False  # the last step ended the episode at a life loss, the game going on

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        game_over = bool(terminated or truncated)
        lives = self.env.unwrapped.ale.lives()
        self.life_lost = self.enabled and not game_over and 0 < lives < self.lives
        self.lives = lives
        return obs, reward, terminated or self.life_lost, truncated, {**info, GAME_OVER: game_over}

    def reset(self, *, seed=None, options=None):
        if self.life_lost and seed is None:
            obs, _, terminated, truncated, info = self.env.step(0)
            if terminated or truncated:
                obs, info = self.env.reset(options=options)
        else:
            obs, info = self.env.reset(seed=seed, options=options)
        self.life_lost = False
        self.lives = self.env.unwrapped.ale.lives()
        return obs, info


class FireReset(gymnasium.Wrapper):
    """FIRE, then action 2, after every reset (baselines' FireResetEnv): games such as Breakout wait for it."""

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        for action in (1, 2):
            obs, _, terminated, truncated, info = self.env.step(action)
            if terminated or truncated:
                obs, info = self.env.reset(options=options)
        return obs, info


def needs_fire(env: gymnasium.Env) -> bool:
    meanings = env.unwrapped.get_action_meanings()
    return len(meanings) >= 3 and meanings[1] == "FIRE"


def fire_reset_if_needed(env: gymnasium.Env) -> gymnasium.Env:
    return FireReset(env) if needs_fire(env) else env


def atari_wrappers(cfg: AtariConfig, training: bool = True) -> list:
    """The per-copy wrappers of the protocol, innermost first (gymnasium.make_vec's `wrappers`)."""
    from gymnasium.wrappers import AtariPreprocessing, TimeLimit

    wrappers = [
        partial(
            AtariPreprocessing,
            noop_max=cfg.noop_max,
            frame_skip=cfg.frame_skip,
            screen_size=cfg.image_size,
            terminal_on_life_loss=False,
            grayscale_obs=True,
            scale_obs=False,
        )
    ]
    if cfg.max_steps is not None:  # agent steps per game, counted across its lives
        wrappers.append(partial(TimeLimit, max_episode_steps=cfg.max_steps))
    wrappers.append(partial(EpisodicLife, enabled=training and cfg.episodic_life))
    if cfg.fire_reset:
        wrappers.append(fire_reset_if_needed)
    return wrappers


def ale_kwargs(cfg: AtariConfig) -> dict:
    """gymnasium.make's arguments for the base game: one emulator frame per step (AtariPreprocessing skips)."""
    return {
        "frameskip": 1,
        "obs_type": "grayscale",  # AtariPreprocessing reads the screen itself: no RGB copy per emulator frame
        "repeat_action_probability": float(cfg.sticky_actions),
        "full_action_space": bool(cfg.full_action_space),
        "max_num_frames_per_episode": int(cfg.max_frames),
    }


def game_names() -> list[str]:
    return sorted(i[4:-3] for i in gymnasium.registry if i.startswith("ALE/") and i.endswith("-v5"))


def game_id(game: str) -> str:
    """`ALE/<game>-v5`, or a UserError naming the closest games and how to list them all."""
    register_ale_envs("env=atari")
    names = game_names()
    if game not in names:
        close = difflib.get_close_matches(game, names, n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise UserError(
            f"env.game={short(game)!r} is not an ALE game{hint}; pass one of ale-py's {len(names)} games, "
            f"listed by: {LIST_GAMES}"
        )
    return f"ALE/{game}-v5"


# ------------------------------------------------------------------ the TorchRL env (gymnasium backend)
class AtariVectorEnv(VectorGymEnv):
    """VectorGymEnv over the game copies: "observation" uint8 [1, H, W], the game's reward under RAW_REWARD,
    the training reward clipped to its sign (`clip_rewards`), GAME_OVER [1] where a whole game ended."""

    def __init__(self, vec: gymnasium.vector.VectorEnv, device: torch.device, clip_rewards: bool):
        super().__init__(vec, device)
        self.clip_rewards = clip_rewards
        n = vec.num_envs
        height, width = vec.single_observation_space.shape
        self._frame_shape = (1, height, width)
        self.observation_spec = Composite(
            observation=Bounded(0, 255, shape=(n, *self._frame_shape), dtype=torch.uint8, device=device),
            **{
                RAW_REWARD: Unbounded(shape=(n, 1), dtype=torch.float32, device=device),
                GAME_OVER: Categorical(2, shape=(n, 1), dtype=torch.bool, device=device),
            },
            shape=(n,),
            device=device,
        )
        self._obs_dtype = torch.uint8

    def use_evaluation_protocol(self) -> None:
        """Evaluation, records, replays: whole games (no episodic life) and the game's own rewards."""
        self.clip_rewards = False
        for copy in self._env.envs:
            layer = copy
            while isinstance(layer, gymnasium.Wrapper):
                if isinstance(layer, EpisodicLife):
                    layer.enabled = False
                layer = layer.env

    def _frames(self, obs: np.ndarray) -> torch.Tensor:
        return self._tensor(obs, torch.uint8).view(-1, *self._frame_shape)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").detach().cpu().numpy()
        obs, reward, terminated, truncated, info = self._env.step(action)
        done = terminated | truncated
        game_over = np.zeros_like(done)
        if done.any():
            self._pending = obs
            obs = obs.copy()
            final_obs, final_info = info["final_obs"], info["final_info"]
            for i in np.flatnonzero(done):
                obs[i] = final_obs[i]
                game_over[i] = final_info[GAME_OVER][i]
        n = self.batch_size[0]
        raw = self._tensor(reward, torch.float32).view(n, 1)
        return self._out(
            {
                "observation": self._frames(obs),
                **self._step_flags(reward, terminated, truncated),
                "reward": raw.sign() if self.clip_rewards else raw,
                RAW_REWARD: raw,
                GAME_OVER: self._tensor(game_over, torch.bool).view(n, 1),
            }
        )

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        out = super()._reset(tensordict, **kwargs)
        n = self.batch_size[0]
        out.set("observation", out.get("observation").view(n, *self._frame_shape))
        out.set(RAW_REWARD, torch.zeros(n, 1, dtype=torch.float32, device=self.device))
        out.set(GAME_OVER, torch.zeros(n, 1, dtype=torch.bool, device=self.device))
        return out

    def replay_scene(self) -> ImageSceneSpec:
        """Replays draw copy 0's screen in colour (its observation is the 84x84 grayscale)."""
        ale = self._env.envs[0].unwrapped.ale
        return ImageSceneSpec(lambda: ale.getScreenRGB())


def build_gymnasium(cfg: AtariConfig, num_envs: int, device: torch.device) -> EnvBase:
    env_id = game_id(cfg.game)
    vec = make_vector_env(env_id, num_envs, ale_kwargs(cfg), None, wrappers=atari_wrappers(cfg))
    return AtariVectorEnv(vec, device, clip_rewards=cfg.clip_rewards)


# ------------------------------------------------------------------ envpool backend
def envpool_kwargs(cfg: AtariConfig, training: bool) -> dict:
    """envpool.make's options for our protocol (its defaults differ: no sticky actions, its own frame stack)."""
    return {
        "episodic_life": training and cfg.episodic_life,
        "reward_clip": training and cfg.clip_rewards,
        "stack_num": 1,  # env.frame_stack stacks, as for the gymnasium backend
        "frame_skip": cfg.frame_skip,
        "noop_max": cfg.noop_max,
        "repeat_action_probability": float(cfg.sticky_actions),
        "use_fire_reset": cfg.fire_reset,
        "img_height": cfg.image_size,
        "img_width": cfg.image_size,
        "gray_scale": True,
        "full_action_space": cfg.full_action_space,
        "max_episode_steps": min(cfg.max_frames // cfg.frame_skip, cfg.max_steps or 10**9),
    }


def _envpool_wrapper_class():
    from torchrl.envs import MultiThreadedEnvWrapper

    class EnvpoolAtariEnv(MultiThreadedEnvWrapper):
        """TorchRL's envpool wrapper with AtariVectorEnv's data: "observation" [1, H, W], reward [1], RAW_REWARD
        (envpool's info "reward": the unclipped one), GAME_OVER (its info "terminated", or a truncation).
        `set_seed` and the evaluation protocol make a new pool (envpool takes both only when it is made)."""

        def __init__(self, task: str, num_envs: int, options: dict, device: torch.device, seed: int = 0):
            self._task, self._options, self._num_envs = task, dict(options), num_envs
            self._seed, self._stepped = seed, False  # a pool not stepped yet under the seed asked: kept
            super().__init__(env=self._make_pool(seed), device=device)

        def _make_pool(self, seed: int):
            import envpool

            return envpool.make(
                self._task, env_type="gymnasium", num_envs=self._num_envs, batch_size=self._num_envs, seed=seed,
                **self._options,
            )  # fmt: skip

        def _make_specs(self, env) -> None:
            from torchrl.envs.libs.gym import set_gym_backend

            with set_gym_backend("gymnasium"):  # TorchRL's own picks the old gym package, not installed here
                self.action_spec = self._get_action_spec()
                output_spec = self._get_output_spec()
                self.observation_spec = output_spec["full_observation_spec"]
                self.reward_spec = output_spec["full_reward_spec"]
                self.done_spec = output_spec["full_done_spec"]

        def _get_observation_spec(self):
            spec = super()._get_observation_spec()
            n = self.num_workers
            spec[RAW_REWARD] = Unbounded(shape=(n, 1), dtype=torch.float32, device=self.device)
            spec[GAME_OVER] = Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device)
            return spec

        def _get_reward_spec(self):
            return Unbounded(shape=(*self.batch_size, 1), device=self.device)

        def _get_done_spec(self):
            flag = Categorical(2, shape=(*self.batch_size, 1), dtype=torch.bool, device=self.device)
            return Composite(
                done=flag, truncated=flag.clone(), terminated=flag.clone(), shape=self.batch_size, device=self.device
            )

        def _reset(self, tensordict: Optional[TensorDictBase] = None) -> TensorDictBase:
            # envpool resets an ended copy itself on its next step (that action ignored, reward 0): a reset of
            # ended copies (TorchRL's "_reset" mask) keeps their last frame; a reset of all starts new games
            if tensordict is None or "_reset" not in tensordict.keys() or not isinstance(self.obs, torch.Tensor):
                self.obs = torch.as_tensor(self._env.reset()[0])
            n = self.num_workers
            return TensorDict(
                {
                    "observation": self.obs.clone(),
                    RAW_REWARD: torch.zeros(n, 1),
                    GAME_OVER: torch.zeros(n, 1, dtype=torch.bool),
                    **self.full_done_spec.zero().to_dict(),
                },
                batch_size=self.batch_size,
                device=self.device,
            )

        def _transform_step_output(self, envpool_output):
            self._stepped = True
            obs, reward, terminated, truncated, info = envpool_output
            n = self.num_workers
            flags = {
                "terminated": torch.as_tensor(terminated).view(n, 1),
                "truncated": torch.as_tensor(truncated).view(n, 1),
            }
            flags["done"] = flags["terminated"] | flags["truncated"]
            self.obs = torch.as_tensor(obs)
            game_over = torch.as_tensor(info["terminated"]).view(n, 1).bool() | flags["truncated"]
            return TensorDict(
                {
                    "observation": self.obs,
                    "reward": torch.as_tensor(reward, dtype=torch.float32).view(n, 1),
                    RAW_REWARD: torch.as_tensor(info["reward"], dtype=torch.float32).view(n, 1),
                    GAME_OVER: game_over,
                    **flags,
                },
                batch_size=self.batch_size,
                device=self.device,
            )

        def _set_seed(self, seed: Optional[int]) -> None:
            seed = None if seed is None else int(seed) % 2**31
            if seed is not None and (seed != self._seed or self._stepped):
                self._env.close()
                self._env, self._seed, self._stepped = self._make_pool(seed), seed, False
                self.obs = None  # the next reset starts the new pool's games

        def use_evaluation_protocol(self) -> None:
            self._options.update(episodic_life=False, reward_clip=False)
            self._env.close()
            self._env, self._stepped = self._make_pool(self._seed), False
            self.obs = None

    return EnvpoolAtariEnv


def build_envpool(cfg: AtariConfig, num_envs: int, device: torch.device) -> EnvBase:
    try:
        import envpool
    except ImportError:
        raise UserError("env.backend=envpool: envpool is not installed; pip install envpool==1.2.5") from None
    game_id(cfg.game)  # the same names and message as the gymnasium backend
    if cfg.noop_max == 0:
        raise UserError(
            "env.noop_max=0 with env.backend=envpool: envpool 1.2.5 crashes (a segfault) without no-ops; "
            "pass env.noop_max=1 or more, or env.backend=gymnasium"
        )
    task = f"{cfg.game}-v5"
    if task not in envpool.list_all_envs():
        raise UserError(f"env.game={short(cfg.game)!r}: envpool has no {task}; use env.backend=gymnasium")
    return _envpool_wrapper_class()(task, num_envs, envpool_kwargs(cfg, training=True), device)


@ENVS.register("atari", config=AtariConfig)
def build_atari(cfg: AtariConfig, num_envs: int, device: torch.device) -> EnvBase:
    if cfg.backend not in BACKENDS:
        raise UserError(f"env.backend={short(cfg.backend)!r} is unknown; pass one of: {', '.join(BACKENDS)}")
    if cfg.normalize_reward:
        raise UserError(
            "env.normalize_reward=true with env=atari: its training rewards are clipped already (env.clip_rewards); "
            "pass env.normalize_reward=false"
        )
    if cfg.backend == "envpool":
        return build_envpool(cfg, num_envs, device)
    return build_gymnasium(cfg, num_envs, device)
