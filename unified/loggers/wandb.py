"""A Weights & Biases run in RUN/wandb/ (`logger=wandb`), through TorchRL's WandbLogger; offline
by default (files only: `wandb sync RUN/wandb/offline-run-*` uploads them), `logger.wandb.mode=online`
to stream it to a W&B account.

Names: train/reward, eval/reward, eval/episode_return, train/<key> (train/fps, train/loss_...), at
W&B's step = frames. A resumed run reopens the same W&B run (its id is in the checkpoint) and
continues its steps; W&B cannot delete logged points, so what the killed run logged after its last
checkpoint stays: online, W&B drops the resumed run's points at steps it already has (steps only
grow); offline, each part is its own offline-run folder with the same id.
"""

from __future__ import annotations

import secrets
import shutil
from pathlib import Path

from unified.config.settings import LoggerConfig, WandbConfig
from unified.loggers.base import LOGGERS, MetricsAtStep, Video


@LOGGERS.register("wandb", WandbConfig)
class WandbLogger(MetricsAtStep):
    @staticmethod
    def wanted(logger_cfg: LoggerConfig) -> bool:
        return bool(logger_cfg.wandb.enabled)

    @classmethod
    def open(cls, logger_cfg: LoggerConfig, run_dir: Path) -> "WandbLogger":
        cfg = logger_cfg.wandb
        return cls(run_dir, str(cfg.mode), cfg.project, cfg.entity)

    def __init__(self, run_dir: Path, mode: str = "offline", project: str = "unified", entity: str | None = None):
        self.run_dir, self.mode, self.project, self.entity = Path(run_dir), mode, project, entity
        self.logger = None  # opened at rewind (with the checkpoint's run id) or at the first point
        self.id, self.step = None, -1

    def _run(self):
        if self.logger is None:
            import wandb
            from torchrl.record.loggers.wandb import WandbLogger as TorchRLWandbLogger

            if (
                wandb.run is not None
            ):  # left open by a run of this process that died (Hydra runs a sweep in one process)
                wandb.run.finish(exit_code=1)
            resuming = self.id is not None  # the checkpoint's run id: reopen that W&B run
            self.id = self.id or secrets.token_hex(4)
            self.logger = TorchRLWandbLogger(
                exp_name=self.run_dir.name,
                offline=self.mode == "offline",
                save_dir=str(self.run_dir),
                id=self.id,
                project=self.project,
                entity=self.entity,
                mode=self.mode,
                log_env_packages=False,
                settings=wandb.Settings(console="off"),
                # TorchRL asks for resume="allow" always: W&B warns of it offline, and a fresh run has none to reopen
                resume="allow" if resuming and self.mode != "offline" else None,
            )
        return self.logger

    def _log(self, metrics: dict, step: int) -> None:
        # W&B's own step is the frame count: the x-axis, and what lets an online resume drop repeated steps
        self._run().log_metrics(metrics, step=step, override_global_step=True)
        self.step = max(self.step, step)

    def log_hparams(self, params: dict) -> None:
        self._run().log_hparams(params)  # the run's config, as W&B filters and groups runs by it

    def log_video(self, frames: int, seconds: float, video: Video) -> None:
        import wandb

        # TorchRL's log_video encodes raw frames (moviepy); the mp4 the video logger wrote is handed over as it is
        self._log({"eval/video": wandb.Video(str(video.path), format="mp4")}, frames)

    def position(self) -> dict:
        return {"id": self.id, "step": self.step} if self.id else {}

    def rewind(self, position: dict) -> None:
        self.close()
        self.id, self.step = position.get("id"), int(position.get("step", -1))
        if (
            self.id is None and self.mode == "offline"
        ):  # a restart: the earlier part's offline runs go, as its CSV rows do
            for folder in (self.run_dir / "wandb").glob("offline-run-*"):
                shutil.rmtree(folder, ignore_errors=True)
        self._run()

    def close(self) -> None:
        if self.logger is not None:
            self.logger.experiment.finish()
            self.logger = None
