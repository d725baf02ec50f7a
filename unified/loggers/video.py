"""logger.video_every=FRAMES: a video of one greedy episode every FRAMES frames, RUN/videos/<frames>.mp4
(H.264 through imageio-ffmpeg, whose wheel carries its own ffmpeg: pip install 'unified[video]'),
also sent to TensorBoard, W&B and MLflow when they are on.

The episode comes from the experiment (`_log_video`, outside the training clock, RNG states put back), played by
unified.episodes.camera's `video_replayer`; this module turns it into a Video and writes the mp4. Envs that draw
no picture are refused before training starts.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from unified.common.errors import UserError
from unified.config.settings import LoggerConfig
from unified.envs.base import ImageSceneSpec, MujocoSceneSpec, scene_spec
from unified.loggers.base import LOGGERS, Logger, Video
from unified.loop.schedule import Every

FOLDER = "videos"
MIN_SIDE = 128  # small pictures (Catch's 10x5 board) are scaled up by whole pixels to at least this


def can_render(env) -> bool:
    return isinstance(scene_spec(env), (ImageSceneSpec, MujocoSceneSpec))


def video_schedule(logger_cfg: LoggerConfig, env, env_name: str, frames: int) -> Every:
    """When videos are due (logger.video_every); refuses, in one line, an env that draws no picture."""
    period = logger_cfg.video_every
    if period and not can_render(env):
        raise UserError(
            f"logger.video_every={period}: env={env_name} draws no picture (videos come from envs that draw "
            "themselves, catch and driving, and from MuJoCo envs); pass logger.video_every=0"
        )
    return Every(period, frames)


def episode_video(episode, run_dir: Path, frames: int) -> Video:
    """An episode played by video_replayer as a Video (its mp4 is RUN/videos/<frames>.mp4)."""
    pictures = [step.scene for step in episode.steps]
    if episode.final_scene is not None:
        pictures.append(episode.final_scene)
    video = np.stack([_rgb(p) for p in pictures])
    scale = max(1, -(-MIN_SIDE // min(video.shape[1:3])))
    if scale > 1:
        video = video.repeat(scale, axis=1).repeat(scale, axis=2)
    video = np.pad(
        video, ((0, 0), (0, video.shape[1] % 2), (0, video.shape[2] % 2), (0, 0)), mode="edge"
    )  # H.264: even sides
    fps = float(min(max(episode.layout.fps, 1.0), 60.0))
    return Video(np.ascontiguousarray(video), fps, Path(run_dir) / FOLDER / f"{frames}.mp4")


def _rgb(picture: np.ndarray) -> np.ndarray:
    picture = np.asarray(picture)
    if picture.dtype != np.uint8:
        picture = (
            (np.clip(picture, 0, 1) * 255).astype(np.uint8) if picture.dtype.kind == "f" else picture.astype(np.uint8)
        )
    if picture.ndim == 2:
        picture = picture[..., None]
    return np.repeat(picture, 3, axis=2) if picture.shape[2] == 1 else picture[..., :3]


def write_mp4(path: Path, video: np.ndarray, fps: float) -> None:
    """[T, H, W, 3] uint8 (even H and W) as an H.264 mp4, through a temporary file and a rename."""
    import imageio_ffmpeg

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.mp4")
    writer = imageio_ffmpeg.write_frames(
        str(tmp), (video.shape[2], video.shape[1]), fps=fps, macro_block_size=1, ffmpeg_log_level="error"
    )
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
