"""The loggers' files read back with each engine's own reader, offline: Rerun's recording (RrdReader),
TensorBoard's event files (EventAccumulator), W&B's offline run file (its protobuf records), MLflow's
file store (plain text); several at once, a resumed run, a missing engine, Rerun's analytics."""

from __future__ import annotations

import csv
import json
import os
import re
import struct
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from conftest import ROOT, TINY, run_config, run_main


def test_rerun_recording_holds_the_learning_curves_on_both_timelines(tmp_path):
    run_config(["logger=rerun", *TINY], tmp_path / "run")
    reader = RrdReader(tmp_path / "run" / "recording.rrd")
    assert [r.recording_id for r in reader.recordings()] == ["run"]  # one recording, named after the run folder
    assert len(reader.blueprints()) == 1  # opens on the curves
    rows, timelines = Counter(), {}
    for chunk in reader.stream().collect().stream():
        rows[str(chunk.entity_path)] += chunk.num_rows
        timelines[str(chunk.entity_path)] = set(chunk.timeline_names)
    with open(tmp_path / "run" / "metrics.csv") as fh:
        windows = len(list(csv.DictReader(fh)))
    with open(tmp_path / "run" / "eval.csv") as fh:
        evaluations = len(list(csv.DictReader(fh)))
    assert windows > 0 and rows["/reward/train"] == windows
    assert evaluations > 0 and rows["/reward/eval"] == evaluations
    assert rows["/train/loss_objective"] > 0 and rows["/train/fps"] > 0
    for entity in ("/reward/train", "/reward/eval", "/train/fps"):
        assert {"frames", "train_time"} <= timelines[entity], timelines[entity]


def test_updates_csv_gains_the_loss_columns_once_an_off_policy_learner_starts(tmp_path):
    run_config(["algo=dqn", "env=cartpole", "algo.learning_starts=256", "env.num_envs=4", *TINY], tmp_path / "run")
    with open(tmp_path / "run" / "updates.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert "loss_q" in rows[0] and "epsilon" in rows[0]
    assert rows[0]["loss_q"] == "" and rows[-1]["loss_q"] != ""  # before learning: empty; after: logged


# --------------------------------------------------------------------------------------------- TensorBoard, W&B, MLflow


def need(*engines: str) -> None:
    for engine in engines:
        pytest.importorskip(
            engine, reason=f"{engine} is not installed: pip install 'unified[{engine}]' (the test extra has it)"
        )


def csv_steps(run_dir: Path) -> dict[str, list]:
    """What the CSV files hold, as the (step, value) series the other engines should hold too."""

    def rows(name):
        with open(run_dir / name) as fh:
            return list(csv.DictReader(fh))

    updates = rows("updates.csv")
    return {
        "train/reward": [(int(r["frames"]), float(r["reward"])) for r in rows("metrics.csv")],
        "eval/reward": [(int(r["frames"]), float(r["reward"])) for r in rows("eval.csv")],
        "train/loss_objective": [(int(r["frames"]), float(r["loss_objective"])) for r in updates],
        "train/fps": [(int(r["frames"]), None) for r in updates],
    }


def tensorboard_series(folder: Path) -> dict[str, list]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(folder), size_guidance={"scalars": 0, "images": 0})
    events.Reload()  # TensorBoard's own reader: purge_step (a resume) applied as TensorBoard shows it
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def wandb_records(path: Path):
    """An offline W&B run file (run-ID.wandb), read without wandb's service or a server: wandb's own
    protobuf records in LevelDB-log framing (32 KiB blocks, each record a 7-byte header: crc32, length,
    type full/first/middle/last), after a 7-byte file header `:W&B`, 0xBEE1, version."""
    from wandb.proto import wandb_internal_pb2

    data = path.read_bytes()
    ident, magic, _ = struct.unpack("<4sHB", data[:7])
    assert (ident, magic) == (b":W&B", 0xBEE1)
    block, pos, pending = 32768, 7, b""
    while pos + 7 <= len(data):
        if block - pos % block < 7:  # a block's tail too short for a header is padding
            pos += block - pos % block
            continue
        _, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        if kind == 0:  # zero padding to the block's end
            pos += block - pos % block
            continue
        pending += data[pos + 7 : pos + 7 + length]
        pos += 7 + length
        if kind in (1, 4):  # a full record, or the last part of one
            record = wandb_internal_pb2.Record()
            record.ParseFromString(pending)
            pending = b""
            yield record


def wandb_series(path: Path) -> tuple[str, dict[str, list]]:
    """(the run's id, {metric: [(W&B step, value)]}) of one offline run file."""
    run_id, series = None, {}
    for record in wandb_records(path):
        kind = record.WhichOneof("record_type")
        if kind == "run":
            run_id = record.run.run_id
        elif kind == "history":
            items = {item.key or "/".join(item.nested_key): json.loads(item.value_json) for item in record.history.item}
            for key, value in items.items():
                if not key.startswith("_"):
                    series.setdefault(key, []).append((items["_step"], value))
    return run_id, series


def wandb_parts(run_dir: Path) -> list[Path]:
    return sorted((run_dir / "wandb").glob("offline-run-*/run-*.wandb"))


def mlflow_series(run_dir: Path) -> dict[str, list]:
    """The run's metric files in the file store: one `timestamp value step` line per point."""
    [metrics] = list((run_dir / "mlruns").glob("*/*/metrics"))
    return {
        str(p.relative_to(metrics)): [
            (int(line.split()[2]), float(line.split()[1])) for line in p.read_text().splitlines()
        ]
        for p in metrics.rglob("*")
        if p.is_file()
    }


def assert_holds(series: dict[str, list], expected: dict[str, list], engine: str) -> None:
    for name, points in expected.items():
        assert [s for s, _ in series.get(name, [])] == [s for s, _ in points], f"{engine}: {name}"
        for (_, got), (_, want) in zip(series[name], points):
            if want is not None:
                assert got == pytest.approx(want, rel=1e-5, abs=1e-6), f"{engine}: {name}"


def test_several_loggers_at_once_from_the_command_line(tmp_path, monkeypatch):
    need("tensorboard", "wandb", "mlflow")
    monkeypatch.delenv("WANDB_MODE", raising=False)  # offline by the config's default, not by the environment
    result = run_main("logger=[csv,rerun,tensorboard,wandb,mlflow]", *TINY, "hydra.run.dir=run", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "wandb: WARNING" not in result.stderr  # e.g. a `resume` W&B ignores offline, on a fresh run
    run = tmp_path / "run"
    expected = csv_steps(run)
    assert (
        len(expected["train/reward"]) > 0
        and len(expected["eval/reward"]) > 0
        and len(expected["train/loss_objective"]) > 0
    )
    assert (run / "recording.rrd").is_file()
    assert_holds(tensorboard_series(run / "tensorboard"), expected, "tensorboard")
    [part] = wandb_parts(run)
    assert_holds(wandb_series(part)[1], expected, "wandb")
    assert_holds(mlflow_series(run), expected, "mlflow")
    # each tracker files the run under its hyperparameters and ends with the summary's numbers
    summary = json.loads((run / "summary.json").read_text())
    names = {"algo.name": config_value(run, "algo", "name"), "env.name": config_value(run, "env", "name")}
    lr = float(config_value(run, "algo", "lr"))
    ending = {"summary/max_reward": summary["max_reward"], "summary/eval.max_reward": summary["eval"]["max_reward"]}
    assert all(isinstance(value, float) for value in ending.values()), ending
    for engine, (params, metrics) in {
        "tensorboard": tensorboard_hparams(run / "tensorboard"),
        "wandb": wandb_config_and_summary(part),
        "mlflow": mlflow_params_and_metrics(run),
    }.items():
        assert {key: params.get(key) for key in names} == names, engine
        assert float(params["algo.lr"]) == pytest.approx(lr), engine
        assert "resume" not in params and "train.frames" not in params, engine  # what a resume may change
        assert {key: metrics.get(key) for key in ending} == pytest.approx(ending), engine


def config_value(run_dir: Path, group: str, key: str):
    from omegaconf import OmegaConf

    return OmegaConf.load(run_dir / "config.yaml")[group][key]


def tensorboard_hparams(folder: Path) -> tuple[dict, dict]:
    """The hparams plugin's session (TensorBoard's own protobufs) and the scalars it names."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import plugin_data_pb2

    events = EventAccumulator(str(folder), size_guidance={"scalars": 0, "tensors": 0})
    events.Reload()
    content = events.PluginTagToContent("hparams")
    start = plugin_data_pb2.HParamsPluginData.FromString(content["_hparams_/session_start_info"]).session_start_info
    params = {}
    for key, value in start.hparams.items():
        params[key] = getattr(value, value.WhichOneof("kind"))
    metrics = {tag: events.Scalars(tag)[-1].value for tag in events.Tags()["scalars"] if tag.startswith("summary/")}
    return params, metrics


def wandb_config_and_summary(path: Path) -> tuple[dict, dict]:
    """The config and summary records of an offline W&B run file."""
    config, summary = {}, {}
    for record in wandb_records(path):
        kind = record.WhichOneof("record_type")
        if kind == "config":
            for item in record.config.update:
                config[item.key] = json.loads(item.value_json)
        elif kind == "summary":
            for item in record.summary.update:
                summary[item.key or "/".join(item.nested_key)] = json.loads(item.value_json)
    return {k: v["value"] if isinstance(v, dict) and "value" in v else v for k, v in config.items()}, summary


def mlflow_params_and_metrics(run_dir: Path) -> tuple[dict, dict]:
    """The run's params and latest metrics, through MLflow's own client."""
    from mlflow.tracking import MlflowClient

    os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
    client = MlflowClient(tracking_uri=(run_dir / "mlruns").resolve().as_uri())
    [experiment] = [e for e in client.search_experiments() if e.name == "unified"]
    [found] = client.search_runs([experiment.experiment_id])
    return dict(found.data.params), dict(found.data.metrics)  # params as MLflow keeps them: text


# 16 batches of 64 frames, a checkpoint every 4 batches (test_resume.py's BASE)
RESUMED = [
    "train.frames=1024",
    "env.num_envs=4",
    "algo.steps_per_batch=16",
    "checkpoint.every=256",
    "checkpoint.every_seconds=null",
    "eval.every=192",
    "eval.steps=40",
    "metrics.window=16",
    "progress=none",
]


class Killed(BaseException):
    """The process dies here: no handler, no final checkpoint, the loggers left open."""


def test_a_resumed_run_shows_each_point_once(tmp_path, monkeypatch):
    need("tensorboard", "wandb", "mlflow")
    from unified.algorithms import ALGORITHMS

    cls, calls = ALGORITHMS["ppo"].target, [0]
    update = cls.update

    def dying(
        self, *args, **kwargs
    ):  # dies as its 7th update starts: batches 5 and 6 were logged after the checkpoint at 256
        calls[0] += 1
        if calls[0] == 7:
            raise Killed
        return update(self, *args, **kwargs)

    run = tmp_path / "run"
    with monkeypatch.context() as m:
        m.setattr(cls, "update", dying)
        with pytest.raises(Killed):
            run_config(["logger=[tensorboard,wandb,mlflow]", "algo=ppo", *RESUMED], run)
    killed = tensorboard_series(run / "tensorboard")["train/fps"]
    assert [s for s, _ in killed] == [
        64 * i for i in range(1, 7)
    ]  # what the kill left: two batches past the checkpoint
    run_config(["resume=true"], run)

    expected = csv_steps(run)
    assert [s for s, _ in expected["train/fps"]] == [64 * i for i in range(1, 17)]
    assert_holds(
        tensorboard_series(run / "tensorboard"), expected, "tensorboard"
    )  # purge_step hid the killed run's 320, 384
    assert_holds(mlflow_series(run), expected, "mlflow")  # the file store's lines cut back to the checkpoint
    parts = wandb_parts(run)
    # offline-run-DATE_TIME-ID (W&B adds -1 when both parts start in the same second): the same W&B run, continued
    assert len({re.match(r"offline-run-\d{8}_\d{6}-([0-9a-z]+)", p.parent.name).group(1) for p in parts}) == 1
    (_, first), (_, second) = [wandb_series(p) for p in parts]
    steps = lambda series: [s for s, _ in series["train/fps"]]  # noqa: E731
    assert steps(second) == [64 * i for i in range(5, 17)]  # the resumed part starts after the checkpoint
    # W&B cannot delete points: the killed part's two batches past the checkpoint stay in its own file
    assert sorted(set(steps(first)) | set(steps(second))) == [64 * i for i in range(1, 17)]
    assert set(steps(first)) & set(steps(second)) == {320, 384}


@pytest.mark.parametrize(
    "engine,override",
    [
        ("wandb", "logger=wandb"),
        ("tensorboard", "logger=[csv,tensorboard]"),
        ("mlflow", "logger=mlflow"),
        ("imageio_ffmpeg", "logger.video_every=64"),
    ],
)
def test_a_missing_engine_is_one_line_before_any_work(tmp_path, monkeypatch, engine, override):
    monkeypatch.setitem(sys.modules, engine, None)  # as if not installed: importlib finds no spec
    result = run_main(override, "env=catch", "train.frames=256", cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    name = {"imageio_ffmpeg": "video"}.get(engine, engine)
    what = (
        "logger.video_every needs imageio-ffmpeg" if engine == "imageio_ffmpeg" else f"logger={engine} needs {engine}"
    )
    assert result.stderr.strip() == f"unified-run: error: {what}: pip install 'unified[{name}]'"
    assert not list(tmp_path.glob("outputs/*/*"))  # refused before the run folder


def test_composing_and_validating_imports_no_logger_engine():
    code = (
        "import sys\nfrom unified.config.schemas import compose_config\n"
        "from unified.config.validation import validate\n"
        "cfg = compose_config(['logger=[csv,rerun,tensorboard,wandb,mlflow]', 'logger.video_every=64', 'env=catch'])\n"
        "validate(cfg)\n"
        "print(sorted(m for m in ('tensorboard', 'wandb', 'mlflow', 'rerun', 'imageio_ffmpeg') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_a_restart_before_the_first_checkpoint_drops_what_the_engines_wrote(tmp_path):
    need("tensorboard", "mlflow")
    from unified.config.schemas import compose_config
    from unified.loggers import open_loggers
    from unified.metrics import Window

    cfg = compose_config(["logger=[tensorboard,mlflow]"])
    loggers = open_loggers(cfg.logger, tmp_path)
    loggers.log_window("train", Window(1, 64, 0.1, 3.0))
    loggers.log_scalars(64, 0.1, {"loss_objective": 0.5})
    loggers.close()
    open_loggers(cfg.logger, tmp_path, []).close()  # a restart: every logger back to its start
    assert tensorboard_series(tmp_path / "tensorboard").get("train/reward", []) == []
    assert not list((tmp_path / "mlruns").glob("*/*/metrics/train/reward"))


# ---------------------------------------------------------------------------------------------- Rerun's analytics
@pytest.mark.parametrize("allowed", [False, True])
def test_the_spawned_rerun_viewer_runs_with_analytics_off_unless_allowed(tmp_path, monkeypatch, allowed):
    import rerun as rr

    from unified.loggers.rerun import RerunLogger

    seen = {}
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setattr(rr.RecordingStream, "spawn", lambda self, *a, **k: seen.setdefault("CI", os.environ.get("CI")))
    monkeypatch.setattr(rr.RecordingStream, "set_sinks", lambda self, *a, **k: None)  # never a real viewer in tests
    RerunLogger(tmp_path, "run", spawn=True, analytics=allowed).close()
    assert seen["CI"] == (None if allowed else "1")  # Rerun turns its analytics off on CI
    assert "CI" not in os.environ  # only while the viewer starts


def test_rerun_analytics_are_off_by_default_and_the_user_can_turn_them_on():
    from unified.config.schemas import compose_config

    assert compose_config(["logger=rerun", "logger.spawn=true"]).logger.rerun_analytics is False
    assert compose_config(["logger=rerun", "logger.rerun_analytics=true"]).logger.rerun_analytics is True


def test_each_logger_option_turns_on_its_own_logger_and_a_list_turns_on_each():
    from unified.loggers import LOGGERS, wanted

    from conftest import compose_config

    options = sorted(p.stem for p in (ROOT / "conf" / "logger").glob("*.yaml"))
    assert set(options) == set(LOGGERS) - {"video"}  # video has no option: logger.video_every
    for name in options:
        assert wanted(compose_config([f"logger={name}"]).logger) == sorted({"csv", name}, key=lambda n: n != "csv")
    everything = compose_config(["logger=[csv,rerun,tensorboard,wandb,mlflow]", "logger.video_every=100"]).logger
    assert wanted(everything) == [
        "csv",
        "video",
        "mlflow",
        "rerun",
        "tensorboard",
        "wandb",
    ]  # the files first, then by name
    assert wanted(compose_config(["logger=[rerun,tensorboard]"]).logger) == [
        "csv",
        "rerun",
        "tensorboard",
    ]  # CSV always
