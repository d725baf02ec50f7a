"""Typed config schemas (unified.config.schemas stores them in Hydra's ConfigStore).

The top-level schema is `Config`; the schema of each env / algo / network option is the config
dataclass its component was registered with, stored under `schema/<group>/<name>` and extended
by the option's yaml in `conf/<group>/`. A wrong type or an unknown key fails at composition,
before any work starts.

Every numeric field declares the values it accepts as field metadata (`positive`, `at_least`,
`unit_interval`, `between`, `finite` below); unified.config.validation checks a composed config against
them, in one place, before any work starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Callable, ClassVar, Optional

from omegaconf import MISSING


def _conf_dir() -> str:
    """The yaml tree Hydra composes from: the package's own conf/ (a wheel or `pip install .`, whose build
    copies the repo's conf/ in: setup.py), else the repo's conf/ beside the package (an editable install)."""
    package = Path(__file__).resolve().parent.parent  # unified/
    packaged = package / "conf"
    return str(packaged if (packaged / "config.yaml").is_file() else package.parent / "conf")


CONF_DIR = _conf_dir()

RANGE = "unified.range"  # the field-metadata key of a numeric field's Range
MAX_INT = 2**53  # any integer field: above this it is a typo (and no longer exact as a float)
MAX_SEED = 2**32 - 1  # seeds torch, numpy, random and every env (TorchRL's seed chain works modulo 2**32 - 1)


@dataclass(frozen=True)
class Range:
    """The values a numeric field accepts (for a list field: each of its items). nan and inf are
    refused unless `nonfinite`; `example` is the value the error message suggests when the default is
    None (an Optional field)."""

    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False  # low itself is refused
    high_open: bool = False
    nonfinite: bool = False
    example: Any = None

    def __contains__(self, value) -> bool:
        if isinstance(value, float) and math.isnan(value):
            return self.nonfinite
        if isinstance(value, float) and math.isinf(value) and not self.nonfinite:
            return False
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            return False
        return not (self.high is not None and (value > self.high or (self.high_open and value == self.high)))

    def describe(self, integer: bool = False) -> str:
        """'positive (> 0)', '>= 1', 'in [0, 1]', 'in (0, 1]', ... ('' when any finite number goes);
        `integer`: open bounds as the closed integer ones ((0, 8] as [1, 8])."""
        if self.low is not None and self.low == 0 and self.low_open and self.high is None:
            return "positive (> 0)"
        low, low_open, high, high_open = self.low, self.low_open, self.high, self.high_open
        if integer and low is not None and low_open:
            low, low_open = math.floor(low) + 1, False
        if integer and high is not None and high_open:
            high, high_open = math.ceil(high) - 1, False
        if low is not None and high is not None:
            return f"in {'(' if low_open else '['}{_number(low)}, {_number(high)}{')' if high_open else ']'}"
        if low is not None:
            return f"{'>' if low_open else '>='} {_number(low)}"
        if high is not None:
            return f"{'<' if high_open else '<='} {_number(high)}"
        return ""


def _number(value) -> str:
    return str(int(value)) if isinstance(value, float) and value.is_integer() and abs(value) < 1e16 else str(value)


def between(
    low: Optional[float],
    high: Optional[float],
    default: Any = None,
    *,
    factory: Optional[Callable[[], Any]] = None,
    low_open: bool = False,
    high_open: bool = False,
    example: Any = None,
    nonfinite: bool = False,
):
    """A dataclass field (default or factory) whose values must lie between low and high (None: unbounded)."""
    metadata = {RANGE: Range(low, high, low_open, high_open, nonfinite, example)}
    if factory is not None:
        return field(default_factory=factory, metadata=metadata)
    return field(default=default, metadata=metadata)


def positive(default: Any = None, *, high: Optional[float] = None, **kwargs):
    """> 0 (an int: >= 1), at most `high`."""
    return between(0, high, default, low_open=True, **kwargs)


def at_least(low: float, default: Any = None, *, high: Optional[float] = None, **kwargs):
    """>= low, at most `high`."""
    return between(low, high, default, **kwargs)


def unit_interval(default: Any = None, *, low_open: bool = False, high_open: bool = False, **kwargs):
    """In [0, 1] (a probability, a discount, a mixing rate); low_open / high_open exclude 0 / 1."""
    return between(0, 1, default, low_open=low_open, high_open=high_open, **kwargs)


def finite(default: Any = None, **kwargs):
    """Any finite number (a reward, a target): only nan and inf are refused."""
    return between(None, None, default, **kwargs)


class Choice(str, Enum):
    """A config option with a fixed set of string values: it compares, prints and formats as its value
    (`cfg.mode == "eval"`, f"{cfg.mode}" is "eval"), so nothing unwraps `.value`."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


class Mode(Choice):
    train = "train"  # learn, evaluating and checkpointing along the way
    eval = "eval"  # only run the policy of checkpoint.load (the thesis's --run)
    record = "record"  # roll out the policy of checkpoint.load into a demonstration dataset (the thesis's --record)


class Device(Choice):
    cpu = "cpu"
    cuda = "cuda"
    auto = "auto"  # cuda when available


class StopAt(Choice):
    none = "none"  # run the whole budget
    train = "train"  # stop once the last training episodes' mean return reaches metrics.target_return
    eval = "eval"  # stop once an evaluation's mean episode return reaches metrics.target_return
    both = "both"  # stop once both have reached it


class ProgressStyle(Choice):
    auto = "auto"  # a bar on a terminal, log lines otherwise
    bar = "bar"
    log = "log"
    none = "none"


@dataclass
class TrainConfig:
    frames: int = positive(100_000)  # total env interactions (all envs together)
    seconds: Optional[float] = positive(None, example=3600)  # wall-clock training budget (collection + learning)
    episodes: Optional[int] = positive(None, example=100)  # finished-episode budget (the thesis's --epis)
    stop_at_target: StopAt = StopAt.none  # none | train | eval | both: end early once metrics.target_return is reached
    # end early once a training window's reward (docs/metrics.md: mean over env streams) reaches this
    # (within 1e-9), e.g. the thesis's max reward of a table row; the batch holding that window is finished
    stop_at_window: Optional[float] = finite(None, example=200)


@dataclass
class EvalConfig:
    every: int = at_least(0, 10_000)  # frames between evaluations of the current policy; 0 turns them off
    steps: int = positive(1_000)  # env interactions per evaluation rollout (the thesis's window)
    # whole episodes per evaluation (docs/metrics.md, "Evaluation protocol"); None: the eval.steps window.
    # mode=eval resolves None to EVAL_MODE_EPISODES unless eval.steps is given on the command line
    episodes: Optional[int] = positive(None, example=10)
    deterministic: bool = True  # the policy's mode / greedy action; false: sample it (exploration on)
    # eval.episodes: step calls of one evaluation after which an env that has not finished its episodes is an error
    max_steps: int = positive(100_000)


EVAL_MODE_EPISODES = 10  # mode=eval's eval.episodes when neither eval.episodes nor eval.steps is given


@dataclass
class CheckpointConfig:
    every: int = positive(50_000)  # frames between checkpoints (one is always written at the end)
    load: Optional[str] = None  # a checkpoint folder or run folder to start from (the thesis's --load)
    keep: int = positive(2)  # checkpoints kept in the run folder (the newest ones)
    # also a checkpoint every this many seconds of wall clock (so a kill loses at most that); None: by frames only
    every_seconds: Optional[float] = positive(300.0)


@dataclass
class RecordConfig:
    frames: int = positive(
        100_000
    )  # mode=record: env interactions to record (all envs together; rounded up to a multiple of env.num_envs)


@dataclass
class MetricsConfig:
    name: str = "thesis"
    window: int = positive(1_000)  # interactions of one env stream per reward window (thesis 4.1)
    # "solved" criterion (e.g. 475 on CartPole-v1): the summary reports the frames and seconds at
    # which the mean return of the last `target_episodes` training episodes first reached it, and
    # at which an evaluation's mean episode return first did
    target_return: Optional[float] = finite(None, example=475)
    target_episodes: int = positive(10)


@dataclass
class TensorboardConfig:
    engine: ClassVar[str] = "tensorboard"  # the module it needs: pip install 'unified[tensorboard]'
    enabled: bool = (
        False  # logger=tensorboard: event files in RUN/tensorboard/ (`tensorboard --logdir RUN/tensorboard`)
    )


class WandbMode(Choice):
    offline = "offline"  # files only, in RUN/wandb/ (`wandb sync RUN/wandb/offline-run-*` uploads them later)
    online = "online"  # streams to the W&B server (needs an account: `wandb login`)


@dataclass
class WandbConfig:
    engine: ClassVar[str] = "wandb"  # pip install 'unified[wandb]'
    enabled: bool = False  # logger=wandb: a W&B run in RUN/wandb/
    mode: WandbMode = WandbMode.offline  # offline | online
    project: str = "unified"  # the W&B project the run goes to
    entity: Optional[str] = None  # the W&B user or team (None: the account's default)


@dataclass
class MLflowConfig:
    engine: ClassVar[str] = "mlflow"  # pip install 'unified[mlflow]' (mlflow-skinny)
    enabled: bool = False  # logger=mlflow: an MLflow run in a file store inside the run folder, RUN/mlruns/
    experiment: str = "unified"  # the MLflow experiment the run goes into
    # None: RUN/mlruns (`mlflow ui --backend-store-uri RUN/mlruns`); a server's URI instead
    # (a resume cannot cut its points)
    tracking_uri: Optional[str] = None


@dataclass
class LoggerConfig:
    """CSV always; each other logger has its own switch, set by its option's yaml (conf/logger/), so
    several options at once (`logger=[csv,rerun,tensorboard]`) turn several loggers on."""

    video_engine: ClassVar[str] = "imageio_ffmpeg"  # what logger.video_every needs: pip install 'unified[video]'
    name: str = "csv"  # the option named last on the command line (the switches below decide what runs)
    rerun: bool = False  # write a Rerun recording (recording.rrd) of the learning curves
    spawn: bool = False  # also open a live Rerun viewer (never in tests or CI)
    replay_every: int = at_least(
        0, 0
    )  # frames between greedy replay episodes drawn into recording.rrd (needs rerun); 0: none
    rerun_analytics: bool = (
        False  # let the Rerun viewer (spawn=true) send Rerun its usage analytics; false: it runs with them off
    )
    # frames between videos of a greedy episode, RUN/videos/<frames>.mp4
    # (also sent to TensorBoard / W&B when on); 0: none
    video_every: int = at_least(0, 0)
    tensorboard: TensorboardConfig = field(default_factory=TensorboardConfig)
    wandb: WandbConfig = field(default_factory=WandbConfig)
    mlflow: MLflowConfig = field(default_factory=MLflowConfig)


def missing_logger_engine(logger_cfg) -> Optional[str]:
    """The one line saying what to install for the first logger `logger_cfg` turns on whose engine is
    not installed (None: all are there). Looks for the modules without importing them."""
    import dataclasses
    import importlib.util

    for f in dataclasses.fields(LoggerConfig):
        engine = getattr(f.default_factory, "engine", None)
        if engine and logger_cfg[f.name].enabled and importlib.util.find_spec(engine) is None:
            return f"logger={f.name} needs {engine}: pip install 'unified[{f.name}]'"
    if logger_cfg.video_every and importlib.util.find_spec(LoggerConfig.video_engine) is None:
        return "logger.video_every needs imageio-ffmpeg: pip install 'unified[video]'"
    return None


MAX_WORKERS = 64  # collector.workers: more processes than this is a typo on any machine this runs on


@dataclass
class CollectorConfig:
    # processes stepping the envs (env.num_envs split evenly among them; docs/performance.md); 1: this process only
    workers: int = positive(1, high=MAX_WORKERS)


class Direction(Choice):
    maximize = "maximize"  # a higher objective is better (returns, rewards)
    minimize = "minimize"  # a lower objective is better (time_to_max, steps_to_max)


class Aggregate(Choice):
    mean = "mean"
    iqm = "iqm"  # interquartile mean: the middle 50% of the seeds' values (rliable's IQM)
    median = "median"


@dataclass
class TrialConfig:
    """One trial of a sweep (-m), unified.sweeps: its seeds and how their objectives make its value."""

    # runs per trial, seeds seed, seed+1, ...; with more than one, each runs in TRIAL/seed_<seed>/
    seeds: int = positive(1, high=1000)
    aggregate: Aggregate = Aggregate.mean  # mean | iqm | median of the seeds' objectives: the trial's value


@dataclass
class Config:
    env: Any = MISSING
    algo: Any = MISSING
    network: Any = MISSING
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    mode: Mode = Mode.train
    seed: int = between(0, MAX_SEED, 0)  # seeds torch, numpy, random and the envs
    device: Device = Device.cpu
    resume: bool = False  # continue the run in hydra.run.dir from its last checkpoint
    progress: ProgressStyle = ProgressStyle.auto
    threads: int = positive(1, high=1024)  # torch CPU threads (1 is fastest for small networks on 2 cores)
    fast: bool = True  # unified.fast: hand-written stand-ins swapped in after the build; false: pure TorchRL
    # what a sweep's trial returns (to Optuna): a dotted key of summary.json, e.g. eval.max_episode_return,
    # max_reward, time_to_max; a trial whose summary lacks it fails in one line. None: trials return their summary
    objective: Optional[str] = None
    objective_direction: Direction = Direction.maximize  # maximize | minimize the objective (hydra/sweeper=optuna)
    trial: TrialConfig = field(default_factory=TrialConfig)
