"""logger.video_every=FRAMES: a video of one greedy episode every FRAMES frames, RUN/videos/<frames>.mp4
(H.264 through imageio-ffmpeg, whose wheel carries its own ffmpeg: pip install 'unified[video]'),
also sent to TensorBoard, W&B and MLflow when they are on.

The episode is played by unified.replay's Replayer (the experiment's `_log_video`, outside the
training clock, RNG states put back) on its own env copy, whose scene is swapped for a camera: an
env that draws itself (Catch, Driving: `render`) gives its picture, a MuJoCo env (BallBalance,
gymnasium MuJoCo and robotics, dm_control) is rendered offscreen with mujoco.Renderer (MUJOCO_GL,
egl by default: unified/__init__.py). Other envs are refused before training starts.
"""

from __future__ import annotations

import atexit
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

from unified.config import LoggerConfig
from unified.envs.base import ImageSceneSpec, MujocoSceneSpec, scene_spec
from unified.errors import UserError
from unified.loggers.base import LOGGERS, Logger, Video
from unified.schedule import Every

FOLDER = "videos"
MUJOCO_SIZE = (240, 320)  # height, width of a rendered MuJoCo frame (software GL: ~60 ms a frame on a CPU)
MIN_SIDE = 128  # small pictures (Catch's 10x5 board) are scaled up by whole pixels to at least this


def can_render(env) -> bool:
    return isinstance(scene_spec(env), (ImageSceneSpec, MujocoSceneSpec))


def video_schedule(logger_cfg: LoggerConfig, env, env_name: str, frames: int) -> Every:
    """When videos are due (logger.video_every); refuses, in one line, an env that draws no picture."""
    period = logger_cfg.video_every
    if period and not can_render(env):
        raise UserError(f"logger.video_every={period}: env={env_name} draws no picture (videos come from envs that draw "
                        "themselves, catch and driving, and from MuJoCo envs); pass logger.video_every=0")
    return Every(period, frames)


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
            raise UserError(f"logger.video_every: MuJoCo cannot render offscreen with MUJOCO_GL={os.environ.get('MUJOCO_GL')} "
                            f"({type(err).__name__}: {err}); try MUJOCO_GL=egl or osmesa, or logger.video_every=0") from None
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


def video_replayer(cfg, algo, device, seed: int):
    """A Replayer (unified.replay) on its own env copy whose per-step scene is the env's picture."""
    from unified.replay import Replayer
    from unified.replay.scenes import Scene

    class Camera(Scene):
        """A scene whose snapshot is an RGB frame (HxWx3 uint8)."""

        def __init__(self, picture: Callable[[], np.ndarray], survives_done: bool):
            self.picture, self.survives_done = picture, survives_done

        def snapshot(self) -> np.ndarray:
            return np.asarray(self.picture())

        def draw(self, rec, path, snapshot) -> None:
            import rerun as rr

            rec.log(f"{path}/image", rr.Image(snapshot))

    replayer = Replayer.build(cfg, algo, device, seed)
    spec = scene_spec(replayer.env)
    if isinstance(spec, ImageSceneSpec):
        replayer.scene = Camera(spec.render, survives_done=True)
    elif isinstance(spec, MujocoSceneSpec):
        replayer.scene = Camera(MujocoCamera(spec.model, spec.sync), survives_done=spec.survives_done)
    else:
        raise UserError(f"logger.video_every: env={cfg.env.name} draws no picture; pass logger.video_every=0")
    return replayer


def episode_video(episode, run_dir: Path, frames: int) -> Video:
    """An episode played by video_replayer as a Video (its mp4 is RUN/videos/<frames>.mp4)."""
    pictures = [step.scene for step in episode.steps]
    if episode.final_scene is not None:
        pictures.append(episode.final_scene)
    video = np.stack([_rgb(p) for p in pictures])
    scale = max(1, -(-MIN_SIDE // min(video.shape[1:3])))
    if scale > 1:
        video = video.repeat(scale, axis=1).repeat(scale, axis=2)
    video = np.pad(video, ((0, 0), (0, video.shape[1] % 2), (0, video.shape[2] % 2), (0, 0)), mode="edge")  # H.264: even sides
    fps = float(min(max(episode.layout.fps, 1.0), 60.0))
    return Video(np.ascontiguousarray(video), fps, Path(run_dir) / FOLDER / f"{frames}.mp4")


def _rgb(picture: np.ndarray) -> np.ndarray:
    picture = np.asarray(picture)
    if picture.dtype != np.uint8:
        picture = (np.clip(picture, 0, 1) * 255).astype(np.uint8) if picture.dtype.kind == "f" else picture.astype(np.uint8)
    if picture.ndim == 2:
        picture = picture[..., None]
    return np.repeat(picture, 3, axis=2) if picture.shape[2] == 1 else picture[..., :3]


def write_mp4(path: Path, video: np.ndarray, fps: float) -> None:
    """[T, H, W, 3] uint8 (even H and W) as an H.264 mp4, through a temporary file and a rename."""
    import imageio_ffmpeg

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.mp4")
    writer = imageio_ffmpeg.write_frames(str(tmp), (video.shape[2], video.shape[1]), fps=fps, macro_block_size=1,
                                         ffmpeg_log_level="error")
    writer.send(None)
    for frame in video:
        writer.send(frame.tobytes())
    writer.close()
    tmp.replace(path)


@LOGGERS.register("video", None)
class VideoLogger(Logger):
    """The mp4 files (RUN/videos/<frames>.mp4); opened right after CSV, so the engines that take the
    file (W&B, MLflow) find it written."""

    @staticmethod
    def wanted(logger_cfg: LoggerConfig) -> bool:
        return logger_cfg.video_every > 0

    def __init__(self, run_dir: Path):
        self.dir = Path(run_dir) / FOLDER
        self.frames = -1  # the frame count of the last video written

    def log_video(self, frames: int, seconds: float, video: Video) -> None:
        write_mp4(video.path, video.frames, video.fps)
        self.frames = max(self.frames, frames)

    def position(self) -> dict:
        return {"frames": self.frames}

    def rewind(self, position: dict) -> None:
        self.frames = int(position.get("frames", -1))
        for path in self.dir.glob("*.mp4"):
            if path.stem.isdigit() and int(path.stem) > self.frames:
                path.unlink()
