"""unified from Python: `compose` a config, `run` it, `load` a run; both give a `Result`.

    import unified
    result = unified.run(["env=cartpole", "algo=ppo", "train.frames=20000"])
    result.run_dir, result.summary["max_reward"], result.metrics.tail()
    policy, env = unified.load(result.run_dir).policy()

`run` composes exactly as `unified-run OVERRIDES` does (the same conf/, schemas, checks and run
folder rules) and raises unified.common.errors.UserError where the CLI would print its one line
(naming this function's arguments: `run_dir=`, where the CLI's says hydra.run.dir). Ctrl-C during
training raises `RunInterrupted`, a KeyboardInterrupt, after the run's checkpoint is written.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, Optional, Sequence

from omegaconf import DictConfig, OmegaConf

from unified.common.errors import Interrupted, UserError


class Policy(NamedTuple):
    policy: (
        object  # the run's policy, a TorchRL module (run it under set_exploration_type(DETERMINISTIC) to act greedily)
    )
    env: object  # its evaluation env (TorchRL EnvBase), built from the run's own config


@dataclass
class Result:
    """A run folder as Python objects: its config, its summary (None: the run has not finished) and its CSV
    files as pandas DataFrames, read when first asked for."""

    run_dir: Path
    config: DictConfig
    summary: Optional[dict]
    _tables: dict = field(default_factory=dict, repr=False)

    def _table(self, name: str):
        if name not in self._tables:
            import pandas as pd

            path = self.run_dir / name
            self._tables[name] = pd.read_csv(path) if path.is_file() else pd.DataFrame()
        return self._tables[name]

    @property
    def metrics(self):
        """metrics.csv: the training reward windows (frames, seconds, reward, ...), one row per window."""
        return self._table("metrics.csv")

    @property
    def evaluations(self):
        """eval.csv: one row per evaluation."""
        return self._table("eval.csv")

    @property
    def updates(self):
        """updates.csv: losses and frames/s, one row per collected batch."""
        return self._table("updates.csv")

    def policy(self, checkpoint: Optional[str | Path] = None) -> Policy:
        """The policy the run learned (its newest checkpoint, or `checkpoint`) and the run's evaluation env;
        nothing is written into run_dir."""
        from unified.loop.experiment import Experiment

        experiment = Experiment(self.config, self.run_dir)
        experiment.load_weights(str(checkpoint or self.run_dir), full=False)
        policy = experiment.algo.collect_policy
        policy.eval()
        return Policy(policy, experiment.eval_env)

    def replay(self, episodes: int = 1, out: Optional[str | Path] = None) -> Path:
        """Greedy episodes of the run's policy into a Rerun recording (as `unified-replay RUN`); returns its path."""
        from unified.replay.cli import replay

        try:
            return replay(self.run_dir, episodes=episodes, out=None if out is None else str(out))[0]
        except UserError as err:
            raise _in_python_terms(err) from None


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) stopped `unified.run` after writing a checkpoint; `resume` continues it."""

    def __init__(self, run_dir: Path, frames: int, overrides: Sequence[str]):
        self.run_dir, self.frames = Path(run_dir), frames
        self.checkpoint = self.run_dir / "checkpoints"
        self.overrides = [o for o in overrides if not o.startswith("resume=")] + ["resume=true"]
        super().__init__(
            f"stopped at frame {frames}, checkpoint written in {self.checkpoint}; continue with "
            f"unified.run({self.overrides!r}, run_dir={str(self.run_dir)!r})"
        )

    def resume(self) -> Result:
        return run(self.overrides, run_dir=self.run_dir)


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """The config `unified-run OVERRIDES` would run."""
    from unified.config.schemas import compose_config

    return compose_config(list(overrides))


def default_run_dir(overrides: Sequence[str] = ()) -> Path:
    """The run folder `unified-run OVERRIDES` would create (conf/config.yaml's hydra.run.dir), below the current
    folder."""
    from unified.config.schemas import compose_config

    return Path(OmegaConf.select(compose_config(list(overrides), return_hydra_config=True), "hydra.run.dir"))


def _in_python_terms(err: UserError) -> UserError:
    """The CLI's line with this API's argument for the run folder (run_dir=, not hydra.run.dir=)."""
    err.args = (str(err).replace("hydra.run.dir", "run_dir"),)
    return err


def run(overrides: Sequence[str] = (), run_dir: Optional[str | Path] = None) -> Result:
    """Trains (or evaluates, records: mode=...) as `unified-run OVERRIDES`; returns the run as a `Result`.
    run_dir: the run folder (default: a new one, as the CLI names it); `resume=true` with the run_dir of an
    earlier run continues it."""
    from unified.loop.launch import run_experiment

    overrides = list(overrides)
    try:
        folder = Path(run_dir) if run_dir is not None else default_run_dir(overrides)
        cfg = compose(overrides)
        summary = run_experiment(cfg, folder, overrides=overrides)
    except Interrupted as err:
        raise RunInterrupted(folder, err.frames, overrides) from None
    except UserError as err:
        raise _in_python_terms(err) from None
    if cfg.mode != "train":  # eval / record: the summary is this call's, the folder holds no run of its own
        return Result(folder, cfg, summary)
    return load(folder)


def load(run_dir: str | Path) -> Result:
    """A run folder (finished, or stopped: its summary is then None) as a `Result`; nothing is written into it."""
    from unified.config.run_folder import load_run_config

    run_dir = Path(run_dir)
    try:
        cfg = load_run_config(run_dir)
    except UserError as err:
        raise _in_python_terms(err) from None
    path = run_dir / "summary.json"
    summary = json.loads(path.read_text()) if path.is_file() else None
    return Result(run_dir, cfg, summary)
