"""A greedy episode as pictures: `video_replayer` is a Replayer whose per-step scene is the env's picture. An env
that draws itself (Catch, Driving: `render`) gives its picture, a MuJoCo env (BallBalance, gymnasium MuJoCo and
robotics, dm_control) is rendered offscreen with mujoco.Renderer (MUJOCO_GL, egl by default: unified/__init__.py)."""

from __future__ import annotations

import atexit
import os
from typing import Any, Callable

import numpy as np

from unified.common.errors import UserError
from unified.envs.base import ImageSceneSpec, MujocoSceneSpec, scene_spec
from unified.episodes.replayer import Replayer
from unified.episodes.scenes import Scene

MUJOCO_SIZE = (240, 320)  # height, width of a rendered MuJoCo frame (software GL is slow per frame on a CPU)


class MujocoCamera:
    """Renders copy 0 of a MuJoCo env offscreen, from a camera that follows its root body."""

    def __init__(self, model, sync: Callable[[Any], None], size: tuple[int, int] = MUJOCO_SIZE):
        import mujoco

        self.mujoco, self.model, self.sync = mujoco, model, sync
        self.data = mujoco.MjData(model)
        height, width = min(size[0], model.vis.global_.offheight), min(size[1], model.vis.global_.offwidth)
        try:
            self.renderer = mujoco.Renderer(model, height, width)
        except Exception as err:  # no OpenGL for MUJOCO_GL here
            raise UserError(
                f"logger.video_every: MuJoCo cannot render offscreen with MUJOCO_GL={os.environ.get('MUJOCO_GL')} "
                f"({type(err).__name__}: {err}); try MUJOCO_GL=egl or osmesa, or logger.video_every=0"
            ) from None
        self.camera = mujoco.MjvCamera()
        mujoco.mjv_defaultFreeCamera(model, self.camera)
        mujoco.mj_kinematics(model, self.data)  # the reference pose: how large the moving part is
        moving = [g for g in range(model.ngeom) if model.body_weldid[model.geom_bodyid[g]] != 0]
        solid = [g for g in range(model.ngeom) if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]
        if moving:  # follow the robot (a cheetah runs away), far enough to see it and what it moves in (a maze)
            self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self.camera.trackbodyid = int(model.body_rootid[model.geom_bodyid[moving[0]]])
            # the model's extent counts its 80 m floor: the robot's and the solid scene's own radii instead
            self.camera.distance = max(3.0 * self._reach(moving), 1.5 * self._reach(solid), 0.3)
            self.camera.elevation = -20.0
        atexit.register(self.close)  # before the interpreter's teardown, where MuJoCo's EGL context cannot be freed

    def _reach(self, geoms: list[int]) -> float:
        """How far these geoms reach from their centre (in the reference pose)."""
        centres = self.data.geom_xpos[geoms]
        return float(np.max(np.linalg.norm(centres - centres.mean(0), axis=1) + self.model.geom_rbound[geoms]))

    def __call__(self) -> np.ndarray:
        self.sync(self.data)
        self.mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera)
        return self.renderer.render().copy()

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None


def video_replayer(cfg, algo, device, seed: int, statistics=None):
    """A Replayer on its own env copy whose per-step scene is the env's picture (statistics: Replayer.build's)."""

    class Camera(Scene):
        """A scene whose snapshot is an RGB frame (HxWx3 uint8)."""

        def __init__(self, picture: Callable[[], np.ndarray], survives_done: bool):
            self.picture, self.survives_done = picture, survives_done

        def snapshot(self) -> np.ndarray:
            return np.asarray(self.picture())

        def draw(self, rec, path, snapshot) -> None:
            import rerun as rr

            rec.log(f"{path}/image", rr.Image(snapshot))

    replayer = Replayer.build(cfg, algo, device, seed, statistics)
    spec = scene_spec(replayer.env)
    if isinstance(spec, ImageSceneSpec):
        replayer.scene = Camera(spec.render, survives_done=True)
    elif isinstance(spec, MujocoSceneSpec):
        replayer.scene = Camera(MujocoCamera(spec.model, spec.sync), survives_done=spec.survives_done)
    else:
        raise UserError(f"logger.video_every: env={cfg.env.name} draws no picture; pass logger.video_every=0")
    return replayer
