"""What `unified-run` does with a composed config: check it, pick the run folder's state (a new
run, a resume, a restart before the first checkpoint), then train, evaluate or record."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional, Sequence

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from unified.common.errors import NonFiniteError, UserError
from unified.common.locks import folder_lock
from unified.config.run_folder import FREE_ON_RESUME, IGNORED_ON_RESUME, checkpoint_run_folder
from unified.config.schemas import RUN_GROUPS, named_groups, override_key
from unified.config.settings import EVAL_MODE_EPISODES
from unified.config.validation import check_run_dir, registry_typed, stop_on_full_disk, validate
from unified.loop import checkpoint as ckpt
from unified.loop.experiment import Experiment
from unified.loop.progress import Progress

BUDGET_KEYS = ("train.frames", "train.seconds", "train.episodes")  # given beside resume=true, they extend the run


def checkpoint_run_config(cfg: DictConfig, overrides: Sequence[str]) -> tuple[DictConfig, list[str], str]:
    """mode=eval / record with checkpoint.load inside a run folder (one with config.yaml): the groups
    env, algo and network of that run's config.yaml, each unless the command line names its option
    (env=cartpole: the command line's env); keys given inside a taken group (env.eval_num_envs=4) apply
    on top of the run's. Returns the config, the groups the command line named, and the run's
    "env=... algo=... network=..." ('' when nothing was taken from a run)."""
    if cfg.mode not in ("eval", "record") or not cfg.checkpoint.load or cfg.resume:
        return cfg, [], ""
    from unified.config.run_folder import load_run_config

    source = checkpoint_run_folder(cfg.checkpoint.load)
    if source is None:  # a bare checkpoint folder: the command line's groups (checked against its meta)
        return cfg, [], ""
    keys = [override_key(o) for o in overrides]
    named = named_groups(overrides)
    if len(named) == len(RUN_GROUPS):
        return cfg, named, ""
    run_cfg = load_run_config(source)
    trained = " ".join(f"{g}={run_cfg[g].name}" for g in RUN_GROUPS)
    cfg = cfg.copy()
    for group in RUN_GROUPS:
        if group in named:
            continue
        node = run_cfg[group]
        for key in keys:
            if key.startswith(f"{group}."):
                try:
                    OmegaConf.update(node, key[len(group) + 1 :], OmegaConf.select(cfg, key), merge=False)
                except (
                    OmegaConfBaseException,
                    KeyError,
                    TypeError,
                    ValueError,
                ) as err:  # e.g. a key the run's env option lacks
                    raise UserError(
                        f"{key} does not fit checkpoint.load={cfg.checkpoint.load}'s {group}={node.name} "
                        f"({type(err).__name__}); drop it, or name the {group} too ({group}=NAME)"
                    ) from None
        cfg[group] = node
    validate(cfg)
    return cfg, named, trained


def eval_mode_protocol(cfg: DictConfig, overrides: Sequence[str]) -> None:
    """mode=eval evaluates EVAL_MODE_EPISODES whole episodes unless the command line gives eval.episodes or eval.steps
    (then the thesis's eval.steps window): a default that depends on which keys were given, so set here, where the
    overrides are known; config.yaml records the value used."""
    keys = {override_key(o) for o in overrides}
    if cfg.mode == "eval" and cfg.eval.episodes is None and "eval.steps" not in keys:
        cfg.eval.episodes = EVAL_MODE_EPISODES


def resume_config(cfg: DictConfig, run_dir: Path, overrides: Sequence[str]) -> DictConfig:
    """`resume=true hydra.run.dir=RUN [budget keys]`: RUN's own config.yaml, with the budget keys given.
    Any other key must repeat the run's value; one that would change it is refused, naming it."""
    from unified.config.run_folder import load_run_config

    if not (run_dir / "config.yaml").is_file():
        raise UserError(
            f"resume=true: {run_dir} holds no run (no config.yaml); pass hydra.run.dir=RUN_DIR of the run to continue"
        )
    run_cfg = load_run_config(run_dir)
    given = {override_key(o) for o in overrides}
    for key in sorted(given):
        if key.startswith("hydra.") or key.split(".", 1)[0] in FREE_ON_RESUME or key in BUDGET_KEYS:
            continue
        now, before = _config_at(cfg, key), _config_at(run_cfg, key)
        if now != before:
            raise UserError(
                f"resume=true continues {run_dir} with its own config.yaml, so {key} cannot change "
                f"(run: {_short(before)}, given: {_short(now)}); "
                f"drop it (only {', '.join(BUDGET_KEYS)} extend a run), or start a new run"
            )
    for key in (*BUDGET_KEYS, "progress"):
        if key in given:
            OmegaConf.update(run_cfg, key, OmegaConf.select(cfg, key))
    run_cfg.resume = True
    return run_cfg


def _config_at(cfg: DictConfig, key: str):
    """What `key` (a dotted key, a group such as algo, or experiment: the whole config) sets, as plain data."""
    if key == "experiment":
        node = OmegaConf.masked_copy(cfg, [k for k in cfg if k not in IGNORED_ON_RESUME])
    else:
        node = OmegaConf.select(cfg, key, default=None)
    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node


def _short(value) -> str:
    text = str(value)
    return text if len(text) <= 60 else text[:57] + "..."


def run_experiment(cfg: DictConfig, run_dir: Path, overrides: Optional[Sequence[str]] = None) -> dict:
    """What `unified-run OVERRIDES` does with the config composed from them: train or evaluate, in
    `run_dir`. With resume=true the run's own config.yaml is used, extended by the budget keys among
    `overrides` (the command line's key=value list). One process at a time writes a run folder: its
    lock is taken before anything in it is read, written or removed, and held to the end."""
    run_dir = Path(run_dir)
    check_run_dir(run_dir)  # never into / or a folder holding other files
    with folder_lock(run_dir):
        try:
            return _run_locked(cfg, run_dir, overrides)
        except NonFiniteError as err:
            raise NonFiniteError(f"{err} ({_checkpoint_kept(run_dir)})") from None


def _checkpoint_kept(run_dir: Path) -> str:
    """What a stopped run leaves to start from: its last good checkpoint, or none."""
    latest = run_dir / "checkpoints" / ckpt.LATEST
    try:
        name = latest.read_text(encoding="utf-8").strip() if latest.is_file() else ""
    except (OSError, UnicodeDecodeError):
        name = ""
    if name and (latest.parent / name / "meta.json").is_file():
        return f"the last good checkpoint, {latest.parent / name}, is kept"
    return "no checkpoint was written before it stopped"


@stop_on_full_disk  # ENOSPC / EDQUOT from any write: one line (DiskFullError), not a traceback
def _run_locked(cfg: DictConfig, run_dir: Path, overrides: Optional[Sequence[str]]) -> dict:
    # `unified-run` composed it from the schemas' cached description: checked against the registries, then typed
    cfg = registry_typed(cfg, overrides or [])
    saved = run_dir / "config.yaml"
    restart = False
    if cfg.resume:
        cfg = resume_config(cfg, run_dir, overrides or [])
        validate(cfg)
        ckpt.remove_leftovers(run_dir)  # a checkpoint being written when the run was killed
        restart = not (run_dir / "checkpoints" / ckpt.LATEST).is_file()
        if restart:
            print(
                f"resume=true: {run_dir} has no checkpoint yet (stopped before its first); "
                "starting it over from its config.yaml",
                file=sys.stderr,
            )
    else:
        validate(cfg)
        if cfg.mode == "record" and _stopped_recording(run_dir):
            print(f"{run_dir} holds a recording stopped before it finished; recording it again", file=sys.stderr)
        elif saved.exists() or (run_dir / "checkpoints").exists():
            raise UserError(
                f"{run_dir} already holds a run; pass resume=true to continue it, or choose another hydra.run.dir"
            )
    cfg, named, trained = checkpoint_run_config(cfg, overrides or [])
    eval_mode_protocol(cfg, overrides or [])
    try:
        experiment = Experiment(cfg, run_dir)  # user mistakes in env/algo/network surface here, before any file
    except UserError as err:
        if trained and named:  # part of the run's groups, part of the command line's
            given = " ".join(f"{g}={cfg[g].name}" for g in named)
            raise UserError(
                f"checkpoint.load={cfg.checkpoint.load} was trained with {trained}, which does not fit {given} "
                f"({str(err).split('; ')[0]}); drop {given} to {cfg.mode} it as trained"
            ) from None
        raise
    if cfg.checkpoint.load and not cfg.resume:
        experiment.load_weights(cfg.checkpoint.load, full=False)  # start from (or evaluate) a trained policy
    run_dir.mkdir(parents=True, exist_ok=True)
    if cfg.resume and not restart and cfg.mode == "train":  # written once the checkpoint and logs are accepted
        return experiment.train(resume=True, on_resumed=lambda: write_config(saved, cfg))
    write_config(saved, cfg)  # on resume too: a budget extended there is the run's budget from now on
    if cfg.mode == "eval":
        return experiment.run_eval_only()
    if cfg.mode == "record":
        return record(experiment)
    return experiment.train(resume=cfg.resume and not restart, restart=restart)


def _stopped_recording(run_dir: Path) -> bool:
    """Whether `run_dir` holds only what a killed mode=record leaves: its config.yaml, no dataset, no checkpoints."""
    from unified.common.safe_io import read_run_config
    from unified.datasets.format import DATASET_DIR

    if (run_dir / DATASET_DIR).exists() or (run_dir / "checkpoints").exists():
        return False
    try:
        return read_run_config(run_dir / "config.yaml").get("mode") == "record"
    except UserError:
        return False


def write_config(path: Path, cfg: DictConfig) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(OmegaConf.to_yaml(cfg, resolve=True))
    tmp.replace(path)


def _recorded_observation_spec(env):
    """The spec of the observations a dataset holds: the env's own (env.normalize_obs keeps them beside its own)."""
    from unified.envs.normalization import RAW_OBSERVATION

    spec = env.observation_spec
    return spec[RAW_OBSERVATION] if RAW_OBSERVATION in spec.keys() else spec["observation"]


def record(experiment: Experiment) -> dict:
    """mode=record: the loaded policy, greedy as in evaluation, rolled out on the training env
    (env.num_envs copies) into RUN_DIR/dataset, with its statistics (unified.datasets)."""
    from unified.datasets import describe_action_spec as describe_action
    from unified.datasets import describe_observation, record_demonstrations

    cfg = experiment.cfg
    spec = _recorded_observation_spec(experiment.env)
    info = {
        "env": cfg.env.name,
        "demonstrator": cfg.algo.name,
        "network": cfg.network.name,
        "checkpoint": str(cfg.checkpoint.load),
        "seed": cfg.seed,
        # the "observation" entry (a dict env's other keys: the writer's "observations")
        "observation": describe_observation(spec.shape[len(experiment.env.batch_size) :], spec.dtype),
        "action": describe_action(experiment.algo.action_spec.cpu()),
        "env_config": OmegaConf.to_container(cfg.env, resolve=True),
    }
    progress = Progress(cfg.progress, cfg.record.frames, f"record {cfg.algo.name} {cfg.env.name}")
    try:
        return record_demonstrations(
            experiment.env,
            experiment.algo.collect_policy,
            cfg.record.frames,
            experiment.run_dir,
            info,
            cfg.metrics.window,
            experiment.device,
            progress,
        )
    finally:
        progress.close()
