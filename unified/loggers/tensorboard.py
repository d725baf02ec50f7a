"""TensorBoard event files in RUN/tensorboard/ (`logger=tensorboard`), through TorchRL's
TensorboardLogger: `tensorboard --logdir RUN/tensorboard`.

Names: train/reward, eval/reward, eval/episode_return (the reward windows) and train/<key> (per
batch: train/fps, train/loss_objective, ...), all with step = frames. A resumed run opens its
writer with SummaryWriter's purge_step just past the checkpoint, so TensorBoard hides what the
killed run wrote after it: every step is shown once.
"""

from __future__ import annotations

import io
from pathlib import Path

from torchrl.record.loggers.tensorboard import TensorboardLogger

from unified.config.settings import LoggerConfig, TensorboardConfig
from unified.loggers.base import EPISODE_RETURN, LOGGERS, REWARD, Logger, Video, scalar_name, summary_metrics
from unified.metrics import Window

FOLDER = "tensorboard"


class _PurgingTensorboardLogger(TensorboardLogger):
    # TorchRL's TensorboardLogger has no purge_step: its writer, made here with one
    def __init__(self, log_dir: str, purge_step: int | None):
        self.purge_step = purge_step
        super().__init__(exp_name="", log_dir=log_dir)

    def _create_experiment(self):
        from torch.utils.tensorboard import SummaryWriter

        return SummaryWriter(log_dir=self.log_dir, purge_step=self.purge_step)


@LOGGERS.register("tensorboard", TensorboardConfig)
class TensorBoardLogger(Logger):
    @staticmethod
    def wanted(logger_cfg: LoggerConfig) -> bool:
        return bool(logger_cfg.tensorboard.enabled)

    def __init__(self, run_dir: Path):
        self.dir = Path(run_dir) / FOLDER
        self.logger = None  # opened at rewind (a resume or restart: with purge_step) or at the first point
        self.step = -1  # the last step written
        self.params: dict = {}  # log_hparams's, written with the summary's numbers at the end (the hparams plugin)

    def _writer(self) -> TensorboardLogger:
        if self.logger is None:
            self.logger = _PurgingTensorboardLogger(str(self.dir), None)
        return self.logger

    def log_window(self, stream: str, window: Window) -> None:
        logger = self._writer()
        logger.log_scalar(REWARD[stream], window.reward, step=window.frames)
        if window.episode_return is not None:
            logger.log_scalar(EPISODE_RETURN[stream], window.episode_return, step=window.frames)
        self.step = max(self.step, window.frames)

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        logger = self._writer()
        for key, value in scalars.items():
            logger.log_scalar(scalar_name(key), float(value), step=frames)
        self.step = max(self.step, frames)
        logger.experiment.flush()  # once per batch: what a kill leaves is what a resume cuts back

    def log_video(self, frames: int, seconds: float, video: Video) -> None:
        # TorchRL's log_video (torch's add_video) needs moviepy < 2; the same GIF summary, made with Pillow
        from PIL import Image
        from torch.utils.tensorboard.summary import Summary

        images = [Image.fromarray(frame) for frame in video.frames]
        buffer = io.BytesIO()
        images[0].save(
            buffer,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=max(1, round(1000 / video.fps)),
            loop=0,
        )
        height, width = video.frames.shape[1:3]
        image = Summary.Image(height=height, width=width, colorspace=3, encoded_image_string=buffer.getvalue())
        writer = self._writer().experiment
        writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag="eval/video", image=image)]), frames)
        writer.flush()
        self.step = max(self.step, frames)

    def log_hparams(self, params: dict) -> None:
        self.params = dict(params)

    def log_summary(self, frames: int, summary: dict) -> None:
        # hand-written: SummaryWriter.add_hparams writes into a new sub-folder per call; the plugin's three
        # summaries go into this run's own event file instead, so that one run is one row of its table
        from torch.utils.tensorboard.summary import hparams

        metrics = summary_metrics(summary)
        writer = self._writer().experiment
        experiment, session_start, session_end = hparams(self.params, metrics)
        for event in (experiment, session_start, session_end):
            writer._get_file_writer().add_summary(event, frames)
        for name, value in metrics.items():
            writer.add_scalar(name, value, frames)
        writer.flush()
        self.step = max(self.step, frames)

    def position(self) -> dict:
        return {"step": self.step}

    def rewind(self, position: dict) -> None:
        self.step = int(position.get("step", -1))
        if self.logger is not None:
            self.logger.experiment.close()
        # TensorBoard hides every earlier event at this step or later (a restart: all of them)
        self.logger = _PurgingTensorboardLogger(str(self.dir), self.step + 1)

    def close(self) -> None:
        if self.logger is not None:
            self.logger.experiment.close()
