"""An MLflow run (`logger=mlflow`) in a file store inside the run folder, RUN/mlruns/, through
TorchRL's MLFlowLogger: `mlflow ui --backend-store-uri RUN/mlruns`. (logger.mlflow.tracking_uri
sends it to a server instead.)

Names: train/reward, eval/reward, eval/episode_return, train/<key> (train/fps, train/loss_...), at
step = frames; videos (logger.video_every) become artifacts videos/<frames>.mp4. A resumed run
reopens the same MLflow run (its id is in the checkpoint). MLflow has no call that deletes logged
points, so in the run folder's file store the resume cuts the metric files (plain text, one
`timestamp value step` line per point) back to the checkpoint; a server's store keeps them.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Optional

from torchrl.record.loggers.mlflow import MLFlowLogger as TorchRLMLFlowLogger

from unified.config.settings import LoggerConfig, MLflowConfig
from unified.loggers.base import LOGGERS, MetricsAtStep, Video

FOLDER = "mlruns"


class _ResumingMLFlowLogger(TorchRLMLFlowLogger):
    # TorchRL's MLFlowLogger always starts a new run: this one reopens `run_id` when given
    def __init__(self, experiment: str, tracking_uri: str, run_id: Optional[str], run_name: str):
        self.run_id, self.run_name = run_id, run_name
        super().__init__(exp_name=experiment, tracking_uri=tracking_uri)

    def _create_experiment(self):
        import mlflow

        if (
            mlflow.active_run() is not None
        ):  # left open by a run of this process that died (Hydra runs a sweep in one process)
            mlflow.end_run("KILLED")
        name = self._mlflow_kwargs[
            "name"
        ]  # without TorchRL's artifact_location (the store's root): MLflow's own, per experiment
        experiment = mlflow.get_experiment_by_name(name)
        self.id = experiment.experiment_id if experiment is not None else mlflow.create_experiment(name)
        if self.run_id is not None:
            return mlflow.start_run(run_id=self.run_id)
        return mlflow.start_run(experiment_id=self.id, run_name=self.run_name)


@LOGGERS.register("mlflow", MLflowConfig)
class MLflowLogger(MetricsAtStep):
    @staticmethod
    def wanted(logger_cfg: LoggerConfig) -> bool:
        return bool(logger_cfg.mlflow.enabled)

    @classmethod
    def open(cls, logger_cfg: LoggerConfig, run_dir: Path) -> "MLflowLogger":
        return cls(run_dir, logger_cfg.mlflow.experiment, logger_cfg.mlflow.tracking_uri)

    def __init__(self, run_dir: Path, experiment: str = "unified", tracking_uri: Optional[str] = None):
        self.run_dir, self.experiment = Path(run_dir), experiment
        self.store = None if tracking_uri else self.run_dir / FOLDER  # the file store we own (and may cut)
        self.tracking_uri = tracking_uri or self.store.resolve().as_uri()
        self.logger = None  # opened at rewind (with the checkpoint's run id) or at the first point
        self.run_id, self.step = None, -1

    def _run(self) -> TorchRLMLFlowLogger:
        if self.logger is None:
            if self.store is not None:  # MLflow >= 3.10 refuses a file store unless asked: here it is the point
                os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
            self.logger = _ResumingMLFlowLogger(self.experiment, self.tracking_uri, self.run_id, self.run_dir.name)
            self.run_id = self.logger.experiment.info.run_id
        return self.logger

    def _log(self, metrics: dict, step: int) -> None:
        self._run().log_metrics(metrics, step=step)
        self.step = max(self.step, step)

    def log_hparams(self, params: dict) -> None:
        self._run().log_hparams(params)  # MLflow's params: the same value again (a resume) is accepted

    def log_video(self, frames: int, seconds: float, video: Video) -> None:
        import mlflow

        self._run()
        # TorchRL's log_video re-encodes with torchcodec; the mp4 already written is stored as it is
        mlflow.log_artifact(str(video.path), "videos")

    def position(self) -> dict:
        return {"run_id": self.run_id, "step": self.step} if self.run_id else {}

    def rewind(self, position: dict) -> None:
        self.close()
        self.run_id, self.step = position.get("run_id"), int(position.get("step", -1))
        if self.store is not None:
            if (
                self.run_id is None
            ):  # a restart: the earlier part's runs go (their experiments stay), as its CSV rows do
                for run in self.store.glob("*/*/meta.yaml"):
                    shutil.rmtree(run.parent, ignore_errors=True)
            else:
                for folder in self.store.glob(f"*/{self.run_id}/metrics"):
                    cut_metrics(folder, self.step)
        self._run()

    def close(self) -> None:
        if self.logger is not None:
            import mlflow

            mlflow.end_run()
            self.logger = None


def cut_metrics(folder: Path, step: int) -> None:
    """Drops the points after `step` from a file-store run's metric files (`timestamp value step` lines)."""
    for path in folder.rglob("*"):
        if not path.is_file():
            continue
        lines = path.read_text().splitlines(keepends=True)
        kept = [line for line in lines if int(line.split()[2]) <= step]
        if len(kept) != len(lines):
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_text("".join(kept))
            tmp.replace(path)
