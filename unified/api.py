"""unified from Python: `compose` a config, `run` it, `load` what a run learned.

    import unified
    summary = unified.run(["env=cartpole", "algo=ppo", "train.frames=20000"])
    policy, env, cfg = unified.load(summary_run_dir)

`run` composes exactly as `unified-run OVERRIDES` does (the same conf/, schemas, checks and run
folder rules) and raises unified.common.errors.UserError where the CLI would print its one line.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple, Optional, Sequence

from omegaconf import DictConfig, OmegaConf


class Loaded(NamedTuple):
    policy: (
        object  # the run's policy, a TorchRL module (run it under set_exploration_type(DETERMINISTIC) to act greedily)
    )
    env: object  # its evaluation env (TorchRL EnvBase), built from the run's own config
    config: DictConfig  # the run's resolved config


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """The config `unified-run OVERRIDES` would run."""
    from unified.config.schemas import compose_config

    return compose_config(list(overrides))


def default_run_dir(overrides: Sequence[str] = ()) -> Path:
    """The run folder `unified-run OVERRIDES` would create (conf/config.yaml's hydra.run.dir), below the current
    folder."""
    from unified.config.schemas import compose_config

    return Path(OmegaConf.select(compose_config(list(overrides), return_hydra_config=True), "hydra.run.dir"))


def run(overrides: Sequence[str] = (), run_dir: Optional[str | Path] = None) -> dict:
    """Trains (or evaluates, records: mode=...) as `unified-run OVERRIDES`; returns the run's summary
    (summary.json). run_dir: the run folder (default: a new one, as the CLI names it);
    `resume=true` with the run_dir of an earlier run continues it."""
    from unified.loop.launch import run_experiment

    overrides = list(overrides)
    folder = Path(run_dir) if run_dir is not None else default_run_dir(overrides)
    return run_experiment(compose(overrides), folder, overrides=overrides)


def load(run_dir: str | Path, checkpoint: Optional[str | Path] = None) -> Loaded:
    """The policy a run learned (its newest checkpoint, or `checkpoint`) with the run's env and config;
    nothing is written into run_dir."""
    from unified.config.run_folder import load_run_config
    from unified.loop.experiment import Experiment

    run_dir = Path(run_dir)
    cfg = load_run_config(run_dir)
    experiment = Experiment(cfg, run_dir)
    experiment.load_weights(str(checkpoint or run_dir), full=False)
    policy = experiment.algo.collect_policy
    policy.eval()
    return Loaded(policy, experiment.eval_env, cfg)
