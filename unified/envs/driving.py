"""Driving (thesis section 4.6, the CARLA task) rebuilt as a top-down 2-D street on pymunk.

The thesis's task: a car starts at one point of a street and must drive straight to the final
point; it is rewarded for the distance travelled towards the goal and for speed, and penalised
for collision damage and for time on the sidewalk and in the opposite lane; observations are
84x84 black-and-white images stacked over 3 steps; 4 discrete actions: accelerate, turn left,
turn right, brake. CARLA cannot be installed here, so this is the same task on a
street built in pymunk:

- the street runs along x from the start (x=0) to the goal line (x = street_length); y = 0 is
  the centre line. The car drives in its own lane (y in [-lane_width, 0]); the opposite lane is
  y in [0, lane_width]; sidewalks lie beyond both lanes and building walls beyond them;
- parked cars (static boxes at the kerb of either lane, one per stretch of street so that a way
  past always exists) are placed at random from the env's seed; every reset draws a new layout;
- the car is a pymunk box: each step the action sets its forward speed and yaw rate (no drift,
  turning radius fixed, so it cannot turn on the spot), pymunk moves it and resolves contacts.
  The contact impulse (per unit car mass, so in m/s of velocity lost) is the collision damage.

Reward per step: progress_weight * metres advanced towards the goal + speed_weight * speed
- collision_weight * impulse - sidewalk_weight * (share of the car's corners on a sidewalk)
- opposite_weight * (share in the opposite lane) + goal_reward on reaching the goal line.
An episode ends at the goal (terminated), on a collision with impulse above crash_impulse
(terminated), or after max_steps (truncated).

Batching: pymunk simulates one Space per env (the per-env Python work is a handful of body
property writes and space.step calls); everything else, the controls, rewards, events and the
rendering of all N frames, is tensor ops. Each env's static layout is rasterised once per
episode (at reset) into a strip of grey levels, and one of class ids for the colour render; a
frame is a per-env crop of the strip (one gather) with the car drawn over it as a rotated
rectangle tested against the pixel-coordinate grid. The camera follows the car along the street
(the car a fifth of the way across the frame, the rest is road ahead: 28 m by default) and
shows the street's full width (14 m by default, so a pixel is 1/3 m along and 1/6 m across).

Actions: 0 accelerate, 1 turn left, 2 turn right, 3 brake.
`render(env_index, scale=4)` returns the same view in colour, HxWx3 uint8 (for replays);
`place_car(...)` puts a car where a test wants it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
import pymunk
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from unified.common.errors import UserError
from unified.config.settings import at_least, finite, positive
from unified.envs.base import (
    ENVS,
    EnvConfig,
    ImageSceneSpec,
    load_numpy_rng_state,
    load_tensors_state,
    numpy_rng_state,
    tensors_state,
)


@dataclass
class DrivingConfig(EnvConfig):
    adapter: str = "driving"
    max_steps: Optional[int] = positive(300)  # time limit (truncated); the fastest run needs about 115 steps
    street_length: float = positive(120.0)  # metres from the start to the goal line
    lane_width: float = positive(3.5)  # width of each of the two lanes (m)
    sidewalk_width: float = at_least(0, 2.5)  # width of each sidewalk (m); building walls stand beyond
    num_obstacles: int = at_least(0, 4, high=10_000)  # parked cars placed at random along the street
    max_speed: float = positive(12.0)  # top speed (m/s)
    accel: float = positive(4.0)  # speed gained per second while accelerating (m/s^2)
    brake: float = positive(8.0)  # speed lost per second while braking (m/s^2)
    drag: float = at_least(0, 0.5)  # speed lost per second while turning, as if coasting (m/s^2)
    turn_radius: float = positive(8.0)  # radius of the circle driven while turning (m)
    dt: float = positive(0.1)  # simulated seconds per step
    view_length: float = positive(28.0)  # metres of street the 84x84 frame shows along the street
    view_width: float = positive(14.0)  # metres the frame shows across the street (street and sidewalks: 12 m)
    crash_impulse: float = at_least(0, 4.0)  # a collision impulse (m/s of speed lost) above this ends the episode
    progress_weight: float = at_least(0, 1.0)  # reward per metre advanced towards the goal
    speed_weight: float = at_least(0, 0.05)  # reward per m/s of speed, every step
    # penalty per unit of collision impulse (m/s of speed lost): a crash at speed must cost more than the run-up earned
    collision_weight: float = at_least(0, 10.0)
    sidewalk_weight: float = at_least(0, 1.0)  # penalty per step with the whole car on a sidewalk
    opposite_weight: float = at_least(0, 0.5)  # penalty per step with the whole car in the opposite lane
    goal_reward: float = finite(20.0)  # bonus on reaching the goal line


# Class ids of the rasterised scene, and their grey level (observation) and colour (render).
BUILDING, SIDEWALK, ROAD, MARKING, PARKED, GOAL, CAR = range(7)
GREY = [20, 120, 60, 200, 170, 235, 255]
COLOURS = [(45, 45, 55), (160, 155, 145), (75, 75, 80), (235, 235, 235), (200, 60, 50), (70, 200, 90), (40, 120, 235)]


class DrivingEnv(EnvBase):
    """batch_size [num_envs]; observation uint8 [num_envs, 1, 84, 84]; 4 discrete actions."""

    action_names = ("accelerate", "left", "right", "brake")  # replays' names (unified.envs.base.replay_names)
    frame = 84  # pixels per side of the observation
    car_length, car_width = 4.5, 2.0  # the ego car and the parked cars (m)
    start_x = 4.0  # the car's centre at the start (m)
    back_wall = -2.0  # x of the wall behind the start (m)
    obstacle_zone = (20.0, 12.0)  # parked cars keep this clear after the start / before the goal (m)
    substeps = 4  # pymunk steps per env step (at top speed the car moves 0.3 m per substep)
    camera_lead = 0.2  # the car's place across the frame, as a share of its width
    _has_dynamic_specs = False

    def __init__(self, num_envs: int = 1, cfg: Optional[DrivingConfig] = None, device="cpu"):
        cfg = cfg if cfg is not None else DrivingConfig(name="driving")
        zone = cfg.street_length - sum(self.obstacle_zone)
        if cfg.num_obstacles < 0 or (cfg.num_obstacles > 0 and zone / cfg.num_obstacles < 2 * self.car_length):
            raise UserError(
                f"env: driving fits at most {int(zone // (2 * self.car_length))} obstacles in a "
                f"{cfg.street_length} m street (got num_obstacles={cfg.num_obstacles}); "
                "lengthen the street or use fewer"
            )
        if (
            cfg.lane_width <= self.car_width
            or cfg.sidewalk_width <= 0
            or cfg.dt <= 0
            or cfg.max_speed <= 0
            or cfg.turn_radius <= 0
            or cfg.view_length <= 0
            or cfg.view_width <= 0
        ):
            raise UserError(
                "env: driving needs lane_width > 2 m (the car's width) and positive sidewalk_width, dt, "
                "max_speed, turn_radius, view_length and view_width"
            )
        super().__init__(batch_size=torch.Size([num_envs]), device=device)
        self.cfg, self.num_envs = cfg, num_envs
        self.max_steps = cfg.max_steps

        self.observation_spec = Composite(
            observation=Bounded(0, 255, shape=(num_envs, 1, self.frame, self.frame), dtype=torch.uint8, device=device),
            shape=(num_envs,),
        )
        self.action_spec = Categorical(4, shape=(num_envs,), device=device)
        self.reward_spec = Unbounded(shape=(num_envs, 1), device=device)
        flag = Categorical(2, shape=(num_envs, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(num_envs,))

        # --- geometry of the rasterised street: a strip of class ids per env, the camera crops it ---
        self.res_x, self.res_y = cfg.view_length / self.frame, cfg.view_width / self.frame  # metres per pixel
        self.edge = cfg.lane_width + cfg.sidewalk_width  # |y| of the building walls
        self.end_wall = cfg.street_length + 4.0
        self.strip_x0 = self.back_wall - self.camera_lead * cfg.view_length
        strip_width = math.ceil((self.end_wall + cfg.view_length - self.strip_x0) / self.res_x)
        xs = self.strip_x0 + (torch.arange(strip_width, device=device) + 0.5) * self.res_x  # pixel-centre x
        ys = (
            cfg.view_width / 2 - (torch.arange(self.frame, device=device) + 0.5) * self.res_y
        )  # pixel-centre y (row 0 on top)
        self._strip_x, self._frame_y = xs, ys
        self._base = self._base_layout(xs, ys)  # [84, W] the same for every env: street, markings, goal
        self._grey = torch.tensor(GREY, dtype=torch.uint8, device=device)
        self._colours = torch.tensor(COLOURS, dtype=torch.uint8, device=device)
        self._columns = torch.arange(self.frame, device=device)
        # per action (accelerate, left, right, brake): speed change per step, turn direction (left: counter-clockwise)
        self._speed_change = torch.tensor([cfg.accel, -cfg.drag, -cfg.drag, -cfg.brake], device=device) * cfg.dt
        self._turn = torch.tensor([0.0, 1.0, -1.0, 0.0], device=device)
        self._lead = round(self.camera_lead * self.frame)  # the car's centre column in the frame
        reach = math.ceil(math.hypot(self.car_length, self.car_width) / 2 / self.res_x) + 1
        self._car_columns = slice(max(0, self._lead - reach), min(self.frame, self._lead + reach + 1))

        # --- state: pymunk owns the car's pose; these tensors mirror it for the batched parts ---
        k = cfg.num_obstacles
        self.obstacles = torch.zeros(num_envs, k, 2, device=device)  # parked cars' centres (x, y)
        self.strips = self._base.expand(num_envs, -1, -1).clone()  # [N, 84, W] class ids (render)
        self.grey_strips = self._grey[self.strips.long()]  # [N, 84, W] the same as grey levels (observation)
        self.pose = torch.zeros(num_envs, 3, device=device)  # x, y, heading (rad)
        self.speed = torch.zeros(num_envs, device=device)  # forward speed (m/s)
        self.impulse = torch.zeros(num_envs, device=device)  # collision impulse of the last step
        self.sidewalk = torch.zeros(num_envs, device=device)  # share of corners on a sidewalk, last step
        self.opposite = torch.zeros(num_envs, device=device)  # share of corners in the opposite lane, last step
        self.steps = torch.zeros(num_envs, dtype=torch.long, device=device)
        self.spaces: list[Optional[pymunk.Space]] = [None] * num_envs
        self.bodies: list[Optional[pymunk.Body]] = [None] * num_envs
        self.np_rng = np.random.default_rng()
        # What rebuilds each env's pymunk Space exactly (sim_state): the parked cars as drawn (float64),
        # and every command since the reset, rows (op, a, b, c, d): op 0 steps with velocity (a, b)
        # and yaw rate c, op 1 is place_car(x=a, y=b, heading=c, speed=d).
        self._layouts = np.zeros((num_envs, k, 2))
        self._history: list[list[tuple[float, ...]]] = [[] for _ in range(num_envs)]

    # ------------------------------------------------------------------ layout
    def _set_seed(self, seed: Optional[int]) -> None:
        self.np_rng = np.random.default_rng(seed)

    def _base_layout(self, xs: torch.Tensor, ys: torch.Tensor) -> torch.Tensor:
        cfg = self.cfg
        x, y = xs[None, :], ys[:, None]
        layout = torch.full((ys.numel(), xs.numel()), ROAD, dtype=torch.uint8, device=xs.device)
        layout[(y.abs() > cfg.lane_width).expand_as(layout)] = SIDEWALK
        dashes = (y.abs() < self.res_y) & (torch.remainder(x, 6.0) < 3.0)  # dashed centre line, 2 px thick
        layout[dashes] = MARKING
        goal = (x >= cfg.street_length) & (x < cfg.street_length + 1.0) & (y.abs() <= self.edge)
        layout[goal] = GOAL
        outside = (y.abs() > self.edge) | (x < self.back_wall) | (x > self.end_wall)
        layout[outside] = BUILDING
        return layout

    def _draw_layouts(self, envs: torch.Tensor) -> None:
        """Rasterises the parked cars of `envs` over the base layout (reset only)."""
        x, y = self._strip_x[None, None, :], self._frame_y[None, :, None]
        strips = self._base.expand(len(envs), -1, -1).clone()
        for k in range(self.cfg.num_obstacles):  # a few parked cars: [M, 84, W] each
            ox, oy = self.obstacles[envs, k, 0, None, None], self.obstacles[envs, k, 1, None, None]
            strips[((x - ox).abs() <= self.car_length / 2) & ((y - oy).abs() <= self.car_width / 2)] = PARKED
        self.strips[envs] = strips
        self.grey_strips[envs] = self._grey[strips.long()]

    def _random_obstacles(self, m: int) -> np.ndarray:
        """[m, K, 2]: one parked car per equal stretch of street, at the kerb of a random lane."""
        cfg, k = self.cfg, self.cfg.num_obstacles
        start = self.obstacle_zone[0]
        stretch = (cfg.street_length - sum(self.obstacle_zone)) / max(k, 1)
        along = self.np_rng.uniform(0.0, stretch - 2 * self.car_length, size=(m, k))
        x = start + np.arange(k) * stretch + self.car_length + along
        side = np.where(self.np_rng.random((m, k)) < 0.5, -1.0, 1.0)  # -1: the car's own lane
        kerb = cfg.lane_width - self.car_width / 2 - self.np_rng.uniform(0.1, 0.4, size=(m, k))
        return np.stack([x, side * kerb], axis=-1)

    def _build_space(self, obstacles: np.ndarray) -> tuple[pymunk.Space, pymunk.Body]:
        """One env's world: building walls, end walls, parked cars and the car at the start."""
        space = pymunk.Space()
        static = space.static_body
        e, x0, x1 = self.edge, self.back_wall, self.end_wall
        walls = [
            pymunk.Segment(static, a, b, 0.3)
            for a, b in (
                ((x0, -e - 0.3), (x1, -e - 0.3)),
                ((x0, e + 0.3), (x1, e + 0.3)),
                ((x0 - 0.3, -e), (x0 - 0.3, e)),
                ((x1 + 0.3, -e), (x1 + 0.3, e)),
            )
        ]
        hl, hw = self.car_length / 2, self.car_width / 2
        parked = [
            pymunk.Poly(static, [(ox - hl, oy - hw), (ox + hl, oy - hw), (ox + hl, oy + hw), (ox - hl, oy + hw)])
            for ox, oy in obstacles.tolist()
        ]
        for shape in walls + parked:
            shape.friction, shape.elasticity = 0.5, 0.0
        body = pymunk.Body(1.0, pymunk.moment_for_box(1.0, (self.car_length, self.car_width)))
        body.position = (self.start_x, -self.cfg.lane_width / 2)
        car = pymunk.Poly.create_box(body, (self.car_length, self.car_width))
        car.friction, car.elasticity = 0.5, 0.0
        space.add(body, car, *walls, *parked)
        return space, body

    def _reset(self, tensordict: Optional[TensorDictBase]) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        mask = torch.ones(self.num_envs, dtype=torch.bool) if reset is None else reset.reshape(self.num_envs).cpu()
        envs = mask.nonzero().squeeze(-1)
        obstacles = self._random_obstacles(len(envs))
        for j, i in enumerate(envs.tolist()):
            self.spaces[i], self.bodies[i] = self._build_space(obstacles[j])
            self._layouts[i], self._history[i] = obstacles[j], []
        envs = envs.to(self.device)
        self.obstacles[envs] = torch.as_tensor(obstacles, dtype=torch.float32, device=self.device)
        self._draw_layouts(envs)
        self.pose[envs] = torch.tensor([self.start_x, -self.cfg.lane_width / 2, 0.0], device=self.device)
        for t in (self.speed, self.impulse, self.sidewalk, self.opposite, self.steps):
            t[envs] = 0
        done = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device)
        return TensorDict(
            {"observation": self._observe(), "done": done, "terminated": done.clone(), "truncated": done.clone()},
            batch_size=self.batch_size,
        )

    # ------------------------------------------------------------------ dynamics
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        cfg = self.cfg
        action = tensordict.get("action").reshape(self.num_envs)
        # --- controls, batched: the action sets the forward speed and the yaw rate ---
        speed = (self.speed + self._speed_change[action]).clamp(0.0, cfg.max_speed)
        yaw_rate = self._turn[action] * speed / cfg.turn_radius
        heading = self.pose[:, 2]
        commands = torch.stack([speed * torch.cos(heading), speed * torch.sin(heading), yaw_rate], -1).tolist()

        # --- physics, one pymunk Space per env ---
        state = []
        for body, space, history, (vx, vy, w) in zip(self.bodies, self.spaces, self._history, commands):
            impulse = self._advance(body, space, vx, vy, w)
            history.append((0.0, vx, vy, w, 0.0))
            (x, y), (bvx, bvy) = body.position, body.velocity
            state.append((x, y, body.angle, bvx, bvy, impulse))
        state = torch.tensor(state, dtype=torch.float32, device=self.device)
        x_before = self.pose[:, 0]
        self.pose = state[:, :3]
        heading = self.pose[:, 2]
        # the speed left after contacts: the velocity along the heading (no reversing)
        self.speed = (state[:, 3] * torch.cos(heading) + state[:, 4] * torch.sin(heading)).clamp(0.0, cfg.max_speed)
        self.impulse = state[:, 5]
        self.steps = self.steps + 1
        return self._outcome(progress=self.pose[:, 0] - x_before)

    def _advance(self, body: pymunk.Body, space: pymunk.Space, vx: float, vy: float, w: float) -> float:
        """One env step of one Space with the car driven at (vx, vy, w); returns the contact impulse."""
        body.velocity, body.angular_velocity = (vx, vy), w
        impulse = [0.0]

        def add(arbiter: pymunk.Arbiter) -> None:
            impulse[0] += arbiter.total_impulse.length

        h = self.cfg.dt / self.substeps
        for _ in range(self.substeps):
            space.step(h)
            body.each_arbiter(add)
        return impulse[0]

    def _corners_y(self) -> torch.Tensor:
        """[N, 4] lateral positions of the car's corners."""
        hl, hw = self.car_length / 2, self.car_width / 2
        along = torch.tensor([hl, hl, -hl, -hl], device=self.device)
        across = torch.tensor([hw, -hw, -hw, hw], device=self.device)
        heading = self.pose[:, 2:3]
        return self.pose[:, 1:2] + along * torch.sin(heading) + across * torch.cos(heading)

    def _outcome(self, progress: torch.Tensor) -> TensorDictBase:
        """Rewards and episode ends from the state just reached, all envs at once."""
        cfg = self.cfg
        corners = self._corners_y()
        self.sidewalk = (corners.abs() > cfg.lane_width).float().mean(-1)
        self.opposite = ((corners > 0) & (corners <= cfg.lane_width)).float().mean(-1)
        at_goal = self.pose[:, 0] >= cfg.street_length
        crashed = self.impulse > cfg.crash_impulse
        reward = (
            cfg.progress_weight * progress
            + cfg.speed_weight * self.speed
            - cfg.collision_weight * self.impulse
            - cfg.sidewalk_weight * self.sidewalk
            - cfg.opposite_weight * self.opposite
            + cfg.goal_reward * at_goal.float()
        )
        terminated = at_goal | crashed
        truncated = ~terminated & (self.steps >= self.max_steps) if self.max_steps else torch.zeros_like(terminated)
        done = terminated | truncated
        return TensorDict(
            {
                "observation": self._observe(),
                "reward": reward.unsqueeze(-1),
                "done": done.unsqueeze(-1),
                "terminated": terminated.unsqueeze(-1),
                "truncated": truncated.unsqueeze(-1),
            },
            batch_size=self.batch_size,
        )

    def place_car(self, env_index: int, x: float, y: float, heading: float = 0.0, speed: float = 0.0) -> None:
        """Puts env `env_index`'s car at (x, y) with this heading and forward speed (for tests)."""
        self._place(self.bodies[env_index], self.spaces[env_index], x, y, heading, speed)
        self._history[env_index].append((1.0, x, y, heading, speed))
        self.pose[env_index] = torch.tensor([x, y, heading], device=self.device)
        self.speed[env_index] = speed

    @staticmethod
    def _place(body: pymunk.Body, space: pymunk.Space, x: float, y: float, heading: float, speed: float) -> None:
        body.position, body.angle = (x, y), heading
        body.velocity, body.angular_velocity = (speed * math.cos(heading), speed * math.sin(heading)), 0.0
        space.reindex_shapes_for_body(body)

    # ------------------------------------------------------------------ exact resume
    STATE = ("obstacles", "pose", "speed", "impulse", "sidewalk", "opposite", "steps")

    def sim_state(self) -> dict:
        """The batched tensors, the generator, and what rebuilds each pymunk Space (see env_state in base.py).

        A Space keeps more than its bodies' poses: the contacts of its last steps with their
        accumulated impulses (the solver's warm start), timestamps and its last time step. Rather
        than reach into that, each Space is rebuilt as it was made, from the episode's parked cars,
        and its episode's commands are replayed: the same operations give the same floats.
        """
        bodies = [
            None if car is None else [*car.position, car.angle, *car.velocity, car.angular_velocity]
            for car in self.bodies
        ]
        return {
            **tensors_state(self, self.STATE),
            "rng": numpy_rng_state(self.np_rng),
            "layouts": torch.from_numpy(self._layouts.copy()),
            "history": [
                None if body is None else torch.tensor(ops, dtype=torch.float64).reshape(-1, 5)
                for body, ops in zip(self.bodies, self._history)
            ],
            "bodies": bodies,
        }

    def load_sim_state(self, state: dict) -> None:
        if len(state["history"]) != self.num_envs:
            raise ValueError(f"driving state of {len(state['history'])} envs; this env has {self.num_envs}")
        load_tensors_state(self, state, self.STATE)
        self.np_rng = load_numpy_rng_state(self.np_rng, state["rng"])
        self._layouts[...] = state["layouts"].numpy()
        self._draw_layouts(torch.arange(self.num_envs, device=self.device))  # from the float32 obstacles, as at reset
        for i, (ops, saved) in enumerate(zip(state["history"], state["bodies"])):
            if ops is None:  # never reset
                self.spaces[i] = self.bodies[i] = None
                self._history[i] = []
                continue
            space, body = self._build_space(self._layouts[i])
            self._history[i] = [tuple(row) for row in ops.tolist()]
            for op, a, b, c, d in self._history[i]:
                if op == 0.0:
                    self._advance(body, space, a, b, c)
                else:
                    self._place(body, space, a, b, c, d)
            self.spaces[i], self.bodies[i] = space, body
            replayed = [*body.position, body.angle, *body.velocity, body.angular_velocity]
            if replayed != saved:
                raise RuntimeError(
                    f"driving env {i}: replaying its episode gave the car {replayed}, not the saved {saved}"
                )

    # ------------------------------------------------------------------ rendering
    def _view(self, strips: torch.Tensor, car_value: int, envs: slice = slice(None)) -> torch.Tensor:
        """[M, 84, 84] camera views of `envs`: a crop of each strip with the car drawn over it."""
        x, y, heading = self.pose[envs].unbind(-1)
        first = ((x - self.strip_x0) / self.res_x).floor().long() - self._lead
        first = first.clamp(0, strips.shape[-1] - self.frame)  # never binds: the walls keep the car inside
        columns = first[:, None] + self._columns  # [M, 84] strip columns in view
        view = strips.gather(2, columns[:, None, :].expand(-1, self.frame, -1))
        # The car: pixel centres in the car's frame, inside |along| <= L/2 and |across| <= W/2. It
        # always sits at the same columns of the frame, so only those few columns are tested.
        near = columns[:, self._car_columns]
        dx = (self._strip_x[near] - x[:, None])[:, None, :]  # [M, 1, C]
        dy = (self._frame_y[None, :] - y[:, None])[:, :, None]  # [M, 84, 1]
        cos, sin = torch.cos(heading)[:, None, None], torch.sin(heading)[:, None, None]
        along, across = dx * cos + dy * sin, dy * cos - dx * sin
        car = (along.abs() <= self.car_length / 2) & (across.abs() <= self.car_width / 2)
        view[:, :, self._car_columns] = view[:, :, self._car_columns].masked_fill(car, car_value)
        return view

    def _observe(self) -> torch.Tensor:
        return self._view(self.grey_strips, GREY[CAR]).unsqueeze(1)

    def replay_scene(self) -> ImageSceneSpec:
        """Replays draw copy 0's colour view at half render()'s default scale."""
        return ImageSceneSpec(lambda: self.render(0, scale=2))

    def render(self, env_index: int = 0, scale: int = 4) -> np.ndarray:
        """Env `env_index`'s current view in colour, HxWx3 uint8: the frame enlarged `scale` times
        across, and along the street so that a metre is as long as it is wide (W = H * 2 by default)."""
        one = slice(env_index, env_index + 1)
        classes = self._view(self.strips[one], CAR, one)[0].long()
        image = self._colours[classes]
        along = max(1, round(scale * self.res_x / self.res_y))
        image = image.repeat_interleave(scale, 0).repeat_interleave(along, 1)
        return image.cpu().numpy().copy()


@ENVS.register("driving", config=DrivingConfig)
def build_driving(cfg: DrivingConfig, num_envs: int, device: torch.device) -> EnvBase:
    return DrivingEnv(num_envs, cfg, device=device)
