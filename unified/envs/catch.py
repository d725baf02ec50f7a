"""Catch (thesis section 4.3, "PyGame Catch") as batched torch operations: N screens in one call.

The thesis's task: white balls cross an 80x80 black-and-white screen from right to left; the
agent moves a bar on the left edge up, down or not at all. A ball that reaches the bar scores
+1, one that passes it -1, and a new ball spawns at the right edge on a random row. An env
episode ends when the running score reaches +25 or -25.

Why native torch rather than pygame: the thesis's pygame version renders one screen per Python
call; here the state of all N envs is a few integer tensors, every step moves them with tensor
ops and draws all N frames at once by scattering the ball's and the bar's pixels into zeroed
images (no Python loop over envs), on CPU or GPU.

Actions: 0 stays, 1 moves the bar up (towards row 0), 2 moves it down.
Timing: a ball that reaches the bar column is drawn there for one frame (so the catch or miss
is visible), and the next ball spawns on the following step. With the defaults a ball takes 38
steps from spawn to spawn, so a perfect policy scores about 26 per 1000-step window (the
thesis's maximum was 27).
`render(env_index)` returns the frame of one env as an HxWx3 uint8 image (for replays).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from unified.common.errors import UserError
from unified.config.settings import positive
from unified.envs.base import ENVS, EnvConfig, load_tensors_state, tensors_state


@dataclass
class CatchConfig(EnvConfig):
    adapter: str = "catch"
    size: int = positive(80, high=8192)  # screen width and height in pixels (thesis: 80x80)
    ball_size: int = positive(4, high=8192)  # side of the square ball in pixels
    ball_speed: int = positive(2, high=8192)  # pixels the ball moves left per step
    bar_height: int = positive(16, high=8192)  # length of the agent's bar in pixels
    bar_width: int = positive(2, high=8192)  # thickness of the bar, the columns it occupies at the left edge
    bar_speed: int = positive(4, high=8192)  # pixels the bar moves per up/down action
    end_score: int = positive(25)  # an episode ends when the running score reaches +end_score or -end_score
    max_steps: Optional[int] = positive(None, example=10_000)  # no step limit: episodes end on the score (thesis)


class CatchEnv(EnvBase):
    """batch_size [num_envs]; observation uint8 [num_envs, 1, size, size] (0 black, 255 white)."""

    _has_dynamic_specs = False
    action_names = ("stay", "up", "down")  # replays' names; a replay draws its render(0) image

    def __init__(
        self,
        num_envs: int = 1,
        size: int = 80,
        ball_size: int = 4,
        ball_speed: int = 2,
        bar_height: int = 16,
        bar_width: int = 2,
        bar_speed: int = 4,
        end_score: int = 25,
        max_steps: Optional[int] = None,
        device="cpu",
    ):
        if not (1 <= ball_size and 1 <= bar_width and ball_size + bar_width < size and 1 <= bar_height <= size):
            raise UserError(
                f"env: catch needs 1 <= ball_size, bar_width and ball_size + bar_width < size, 1 <= bar_height <= size "
                f"(got size={size}, ball_size={ball_size}, bar_width={bar_width}, bar_height={bar_height})"
            )
        if ball_speed < 1 or bar_speed < 0 or end_score < 1:
            raise UserError(
                f"env: catch needs ball_speed >= 1, bar_speed >= 0, end_score >= 1 "
                f"(got {ball_speed}, {bar_speed}, {end_score})"
            )
        super().__init__(batch_size=torch.Size([num_envs]), device=device)
        self.num_envs, self.size, self.ball_size, self.ball_speed = num_envs, size, ball_size, ball_speed
        self.bar_height, self.bar_width, self.bar_speed = bar_height, bar_width, bar_speed
        self.end_score, self.max_steps = end_score, max_steps

        self.observation_spec = Composite(
            observation=Bounded(0, 255, shape=(num_envs, 1, size, size), dtype=torch.uint8, device=device),
            shape=(num_envs,),
        )
        self.action_spec = Categorical(3, shape=(num_envs,), device=device)
        self.reward_spec = Unbounded(shape=(num_envs, 1), device=device)
        flag = Categorical(2, shape=(num_envs, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(num_envs,))

        # Flat pixel offsets (row * size + col) of the ball and the bar relative to their top-left
        # corner: drawing is one scatter of these into zeroed frames.
        r = torch.arange(ball_size, device=device)
        self._ball_offsets = (r[:, None] * size + r[None, :]).reshape(-1)
        self._bar_offsets = (
            torch.arange(bar_height, device=device)[:, None] * size + torch.arange(bar_width, device=device)[None, :]
        ).reshape(-1)
        self._move = torch.tensor([0, -bar_speed, bar_speed], device=device)  # bar row change per action

        long = dict(dtype=torch.long, device=device)
        self.ball_x = torch.zeros(num_envs, **long)  # column of the ball's left edge
        self.ball_y = torch.zeros(num_envs, **long)  # row of the ball's top edge
        self.bar_y = torch.zeros(num_envs, **long)  # row of the bar's top edge
        self.score = torch.zeros(num_envs, **long)  # running score of the episode
        self.arrived = torch.zeros(num_envs, dtype=torch.bool, device=device)  # ball at the bar: respawn next step
        self.steps = torch.zeros(num_envs, **long)
        self.rng = torch.Generator(device=device)

    @property
    def spawn_x(self) -> int:
        return self.size - self.ball_size

    def _set_seed(self, seed: Optional[int]) -> None:
        self.rng.manual_seed(int(seed) if seed is not None else torch.seed())

    STATE = ("ball_x", "ball_y", "bar_y", "score", "arrived", "steps")

    def sim_state(self) -> dict:
        """Ball, bar, scores, step counters and the generator (unified.envs.base.env_state)."""
        return {**tensors_state(self, self.STATE), "rng": self.rng.get_state()}

    def load_sim_state(self, state: dict) -> None:
        load_tensors_state(self, state, self.STATE)
        self.rng.set_state(state["rng"])

    def _random_rows(self) -> torch.Tensor:
        return torch.randint(
            0, self.size - self.ball_size + 1, (self.num_envs,), generator=self.rng, device=self.device
        )

    def _reset(self, tensordict: Optional[TensorDictBase]) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        mask = (
            torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
            if reset is None
            else reset.reshape(self.num_envs)
        )
        rows = self._random_rows()
        self.ball_x = torch.where(mask, self.spawn_x, self.ball_x)
        self.ball_y = torch.where(mask, rows, self.ball_y)
        self.bar_y = torch.where(mask, (self.size - self.bar_height) // 2, self.bar_y)
        self.score = torch.where(mask, 0, self.score)
        self.arrived = self.arrived & ~mask
        self.steps = torch.where(mask, 0, self.steps)
        done = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device)
        return TensorDict(
            {"observation": self._draw(), "done": done, "terminated": done.clone(), "truncated": done.clone()},
            batch_size=self.batch_size,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").reshape(self.num_envs)
        self.bar_y = (self.bar_y + self._move[action]).clamp(0, self.size - self.bar_height)
        # A ball that reached the bar last step is replaced by a new one at the right edge.
        self.ball_x = torch.where(self.arrived, self.spawn_x, self.ball_x - self.ball_speed)
        self.ball_y = torch.where(self.arrived, self._random_rows(), self.ball_y)
        self.arrived = self.ball_x <= self.bar_width
        self.ball_x = self.ball_x.clamp_min(self.bar_width)  # drawn touching the bar's column
        caught = (self.ball_y < self.bar_y + self.bar_height) & (self.ball_y + self.ball_size > self.bar_y)
        reward = torch.where(self.arrived, torch.where(caught, 1, -1), 0)
        self.score = self.score + reward
        self.steps = self.steps + 1

        terminated = self.score.abs() >= self.end_score
        truncated = ~terminated & (self.steps >= self.max_steps) if self.max_steps else torch.zeros_like(terminated)
        done = terminated | truncated
        return TensorDict(
            {
                "observation": self._draw(),
                "reward": reward.to(torch.float32).unsqueeze(-1),
                "done": done.unsqueeze(-1),
                "terminated": terminated.unsqueeze(-1),
                "truncated": truncated.unsqueeze(-1),
            },
            batch_size=self.batch_size,
        )

    def _draw(self) -> torch.Tensor:
        """All N frames in one scatter: 255 at the ball's and the bar's pixels, 0 elsewhere."""
        ball = (self.ball_y * self.size + self.ball_x).unsqueeze(-1) + self._ball_offsets
        bar = (self.bar_y * self.size).unsqueeze(-1) + self._bar_offsets
        frames = torch.zeros(self.num_envs, self.size * self.size, dtype=torch.uint8, device=self.device)
        frames.scatter_(1, torch.cat([ball, bar], dim=1), 255)
        return frames.view(self.num_envs, 1, self.size, self.size)

    def render(self, env_index: int = 0) -> np.ndarray:
        """The current frame of env `env_index` as an HxWx3 uint8 image (size x size x 3)."""
        frame = self._draw()[env_index, 0]
        return frame.unsqueeze(-1).expand(-1, -1, 3).cpu().numpy().copy()


@ENVS.register("catch", config=CatchConfig)
def build_catch(cfg: CatchConfig, num_envs: int, device: torch.device) -> EnvBase:
    return CatchEnv(
        num_envs,
        size=cfg.size,
        ball_size=cfg.ball_size,
        ball_speed=cfg.ball_speed,
        bar_height=cfg.bar_height,
        bar_width=cfg.bar_width,
        bar_speed=cfg.bar_speed,
        end_score=cfg.end_score,
        max_steps=cfg.max_steps,
        device=device,
    )
