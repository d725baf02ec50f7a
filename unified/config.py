"""Typed config schemas, registered in Hydra's ConfigStore.

The top-level schema is `Config`; the schema of each env / algo / network option is the config
dataclass its component was registered with, stored under `schema/<group>/<name>` and extended
by the option's yaml in `conf/<group>/`. A wrong type or an unknown key fails at composition,
before any work starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig

CONF_DIR = str(Path(__file__).resolve().parent.parent / "conf")  # the repo's conf/ (editable install)


class Mode(str, Enum):
    train = "train"  # learn, evaluating and checkpointing along the way
    eval = "eval"  # only run the policy of checkpoint.load (the thesis's --run)
    record = "record"  # roll out the policy of checkpoint.load into a demonstration dataset (the thesis's --record)


class Device(str, Enum):
    cpu = "cpu"
    cuda = "cuda"
    auto = "auto"  # cuda when available


class StopAt(str, Enum):
    none = "none"  # run the whole budget
    train = "train"  # stop once the last training episodes' mean return reaches metrics.target_return
    eval = "eval"  # stop once an evaluation's mean episode return reaches metrics.target_return
    both = "both"  # stop once both have reached it


class Progress(str, Enum):
    auto = "auto"  # a bar on a terminal, log lines otherwise
    bar = "bar"
    log = "log"
    none = "none"


@dataclass
class TrainConfig:
    frames: int = 100_000  # total env interactions (all envs together)
    seconds: Optional[float] = None  # wall-clock training budget (collection + learning)
    episodes: Optional[int] = None  # finished-episode budget (the thesis's --epis)
    stop_at_target: StopAt = StopAt.none  # none | train | eval | both: end early once metrics.target_return is reached
    # end early once a training window's reward (docs/metrics.md: mean over env streams) reaches this
    # (within 1e-9), e.g. the thesis's max reward of a table row; the batch holding that window is finished
    stop_at_window: Optional[float] = None


@dataclass
class EvalConfig:
    every: int = 10_000  # frames between evaluations of the current policy; 0 turns them off
    steps: int = 1_000  # env interactions per evaluation rollout (the thesis's window)


@dataclass
class CheckpointConfig:
    every: int = 50_000  # frames between checkpoints (one is always written at the end)
    load: Optional[str] = None  # a checkpoint folder or run folder to start from (the thesis's --load)
    keep: int = 2  # checkpoints kept in the run folder (the newest ones)


@dataclass
class RecordConfig:
    frames: int = 100_000  # mode=record: env interactions to record (all envs together; rounded up to a multiple of env.num_envs)


@dataclass
class MetricsConfig:
    name: str = "thesis"
    window: int = 1_000  # interactions of one env stream per reward window (thesis 4.1)
    # "solved" criterion (e.g. 475 on CartPole-v1): the summary reports the frames and seconds at
    # which the mean return of the last `target_episodes` training episodes first reached it, and
    # at which an evaluation's mean episode return first did
    target_return: Optional[float] = None
    target_episodes: int = 10


@dataclass
class LoggerConfig:
    name: str = "csv"
    rerun: bool = False  # write a Rerun recording (recording.rrd) of the learning curves
    spawn: bool = False  # also open a live Rerun viewer (never in tests or CI)
    replay_every: int = 0  # frames between greedy replay episodes drawn into recording.rrd (needs rerun); 0: none


@dataclass
class Config:
    env: Any = MISSING
    algo: Any = MISSING
    network: Any = MISSING
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    mode: Mode = Mode.train
    seed: int = 0  # seeds torch, numpy, random and the envs
    device: Device = Device.cpu
    resume: bool = False  # continue the run in hydra.run.dir from its last checkpoint
    progress: Progress = Progress.auto
    threads: int = 1  # torch CPU threads (1 is fastest for small networks on 2 cores)


def store_schemas() -> None:
    """Stores `Config` and every registered component's schema in Hydra's ConfigStore."""
    from unified.algorithms import ALGORITHMS
    from unified.envs import ENVS
    from unified.networks import NETWORKS

    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    for registry in (ENVS, ALGORITHMS, NETWORKS):
        for entry in registry.entries():
            cs.store(group=f"schema/{registry.kind}", name=entry.name, node=entry.config)
    cs.store(group="schema/metrics", name="thesis", node=MetricsConfig)
    cs.store(group="schema/logger", name="logger", node=LoggerConfig)


def compose_config(overrides: list[str]) -> DictConfig:
    """The config `unified-run OVERRIDES` would run, composed in-process (tests, benchmarks)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    store_schemas()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("config", overrides=overrides)
