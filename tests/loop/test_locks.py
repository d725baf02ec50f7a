"""One writer per folder (unified.common.locks): a second resume, sweep or recording into a folder in use is refused
in one line naming the holder; a killed holder (SIGKILL, SIGTERM) leaves no lock that blocks the next writer."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from unified.common.errors import UserError
from unified.common.locks import LOCK_FILE, acquire, folder_lock, holder

from conftest import TINY, run_config, run_main, with_switches

DEADLINE_S = 240  # a generous bound on a subprocess's imports and start, never a measure of speed

# `unified-run ARGS` in a new process. With UNIFIED_TEST_HOLD=FOLDER the run takes its folder's lock, touches
# FOLDER/started and waits for FOLDER/go before it writes anything; recordings write in small chunks, so that a
# recording's temporary dataset folder appears within its first batches.
CLI = """
import os, sys, time
from pathlib import Path
import unified.datasets.writer as writer
from unified import cli
from unified.loop import launch

writer.CHUNK_BYTES = 1 << 13
hold = os.environ.get("UNIFIED_TEST_HOLD")
if hold:
    real = launch._run_locked

    def held(*args, **kwargs):
        Path(hold, "started").touch()
        while not Path(hold, "go").exists():
            time.sleep(0.02)
        return real(*args, **kwargs)

    launch._run_locked = held
sys.argv = ["unified-run", *sys.argv[1:]]
cli.main()
"""


def start_cli(*args: str, cwd: Path, hold: Path | None = None) -> subprocess.Popen:
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    if hold is not None:
        hold.mkdir(parents=True, exist_ok=True)
        env["UNIFIED_TEST_HOLD"] = str(hold)
    return subprocess.Popen(
        [sys.executable, "-c", CLI, *with_switches(args)],
        cwd=cwd,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for(proc: subprocess.Popen, found) -> None:
    """Until found() holds; the process must still be running then."""
    deadline = time.monotonic() + DEADLINE_S
    while not found():
        assert proc.poll() is None, f"exited {proc.returncode} before it got there: {proc.stderr.read()}"
        assert time.monotonic() < deadline, "never got there"
        time.sleep(0.02)


def finish(proc: subprocess.Popen, hold: Path) -> str:
    (hold / "go").touch()
    _, err = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == 0, err
    return err


def refusal(result, folder: Path, proc: subprocess.Popen, key: str = "hydra.run.dir") -> None:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith(f"unified-run: error: {folder} is in use by process {proc.pid} (unified-run "), lines[0]
    assert lines[0].endswith(f"); wait for it to finish or stop it, or choose another {key}"), lines[0]


def files(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------------------------------------- the lock itself
HOLDER = """
import fcntl, os, sys
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)
fcntl.lockf(fd, fcntl.LOCK_EX)
os.write(fd, bytes.fromhex(sys.argv[2]))
print("locked", flush=True)
sys.stdin.read()
"""


@pytest.mark.parametrize(
    "text, shown",
    [
        (b"4242 unified-run resume=true\n", "process 4242 (unified-run resume=true)"),
        (b"\xff\xfe\x00garbage\x1b[31m", "another process"),
        (b"-1 x", "another process"),
        (b"99999999999999999999 x", "another process"),
        (b"7 \x1b[2Jcls\x00", "process 7 (?[2Jcls?)"),
        (b"", "another process"),
    ],
)
def test_the_holder_in_the_lock_file_is_only_shown(text, shown):
    assert holder(text) == shown


def test_a_folder_held_by_another_process_is_refused_until_it_is_sigkilled(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(folder / LOCK_FILE), b"\x00\xff 31337 oops".hex()],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "locked"
        with pytest.raises(UserError) as info:
            acquire(folder, "hydra.sweep.dir")
        assert str(info.value) == (
            f"{folder} is in use by another process; "
            "wait for it to finish or stop it, or choose another hydra.sweep.dir"
        )
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert (folder / LOCK_FILE).exists()  # what a SIGKILL leaves: the file, but no lock
    with folder_lock(folder) as lock:
        assert (folder / LOCK_FILE).read_text().startswith(f"{os.getpid()} ")
        assert acquire(folder) is lock  # the same process again: a count, not a second lock
        lock.release()
        assert (folder / LOCK_FILE).exists()
    assert not (folder / LOCK_FILE).exists()  # let go: the folder is as it was


def test_the_lock_makes_a_missing_folder_and_removes_it_again_when_nothing_was_written(tmp_path):
    with folder_lock(tmp_path / "new" / "run"):
        assert (tmp_path / "new" / "run" / LOCK_FILE).is_file()
    assert not (tmp_path / "new" / "run").exists() and (tmp_path / "new").is_dir()
    with folder_lock(tmp_path / "kept"):
        (tmp_path / "kept" / "config.yaml").write_text("x")
    assert [p.name for p in (tmp_path / "kept").iterdir()] == ["config.yaml"]


def test_a_link_in_place_of_the_lock_file_is_refused(tmp_path):
    (tmp_path / "elsewhere").write_text("mine")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / LOCK_FILE).symlink_to(tmp_path / "elsewhere")
    with pytest.raises(UserError, match=r"\.unified\.lock is a symbolic link, not unified's lock file; remove it"):
        acquire(tmp_path / "run")
    assert (tmp_path / "elsewhere").read_text() == "mine"


# ---------------------------------------------------------------------------------------------- second writers
def test_a_second_resume_of_a_folder_in_use_is_refused_and_the_first_finishes(tmp_path):
    run_config(["env=cartpole", *TINY], tmp_path / "run")
    hold = tmp_path / "hold"
    first = start_cli("resume=true", "hydra.run.dir=run", "train.frames=1024", cwd=tmp_path, hold=hold)
    try:
        wait_for(first, (hold / "started").exists)
        before = files(tmp_path / "run")
        second = run_main("resume=true", "hydra.run.dir=run", "train.frames=1024", cwd=tmp_path)
        refusal(second, tmp_path / "run", first)
        assert files(tmp_path / "run") == before  # the refused one wrote, cut back and removed nothing
    finally:
        err = finish(first, hold)
    assert "is in use" not in err
    with open(tmp_path / "run" / "eval.csv", newline="") as fh:
        frames = [row["frames"] for row in csv.DictReader(fh)]
    assert frames and len(frames) == len(set(frames))  # one evaluation per frame count, none written twice
    assert not (tmp_path / "run" / LOCK_FILE).exists()


def test_a_second_sweep_into_a_sweep_folder_in_use_is_refused(tmp_path):
    command = ["-m", "seed=0", "env=cartpole", *TINY, "hydra.sweep.dir=sweep"]
    hold = tmp_path / "hold"
    first = start_cli(*command, cwd=tmp_path, hold=hold)
    try:
        wait_for(first, (hold / "started").exists)  # the sweep's first trial, holding its own folder
        before = files(tmp_path / "sweep")
        second = run_main(*command, cwd=tmp_path)
        refusal(second, tmp_path / "sweep", first, key="hydra.sweep.dir")
        assert files(tmp_path / "sweep") == before
    finally:
        finish(first, hold)
    with open(tmp_path / "sweep" / "sweep.csv", newline="") as fh:
        assert [row["status"] for row in csv.DictReader(fh)] == ["done"]
    assert not list((tmp_path / "sweep").rglob(LOCK_FILE))


@pytest.fixture(scope="module")
def expert(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("expert") / "run"
    run_config(["env=cartpole", "train.frames=256", "checkpoint.every=256", "eval.every=0", "progress=none"], run)
    return run


def test_a_second_recording_into_a_folder_in_use_is_refused(tmp_path, expert):
    command = ["mode=record", f"checkpoint.load={expert}", "record.frames=64", "progress=none", "hydra.run.dir=rec"]
    hold = tmp_path / "hold"
    first = start_cli(*command, cwd=tmp_path, hold=hold)
    try:
        wait_for(first, (hold / "started").exists)
        second = run_main(*command, cwd=tmp_path)
        refusal(second, tmp_path / "rec", first)
        assert [p.name for p in (tmp_path / "rec").iterdir()] == [LOCK_FILE]  # the first's folder is still there
    finally:
        finish(first, hold)
    assert (tmp_path / "rec" / "dataset" / "dataset.json").is_file()


# ---------------------------------------------------------------------------------------------- killed recordings
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_recording_leaves_the_folders_as_they_were_and_the_next_one_succeeds(tmp_path, expert, signum):
    expert_files = files(expert)
    command = ["mode=record", f"checkpoint.load={expert}", "progress=none", "hydra.run.dir=rec"]
    proc = start_cli(*command, "record.frames=1000000", cwd=tmp_path)
    rec = tmp_path / "rec"
    try:
        wait_for(proc, lambda: rec.is_dir() and any(p.name.startswith(".dataset.tmp") for p in rec.iterdir()))
    finally:
        proc.send_signal(signum)
        proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == -signum
    assert files(expert) == expert_files  # the checkpoint and the rest of its run folder: byte for byte
    assert not (rec / "dataset").exists()
    left = {p.name for p in rec.iterdir()}
    assert LOCK_FILE in left  # a kill leaves the file behind, but no lock: the next recording goes ahead

    again = run_main(*command, "record.frames=64", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "holds a recording stopped before it finished; recording it again" in again.stderr
    assert (rec / "dataset" / "dataset.json").is_file()
    assert sorted(p.name for p in rec.iterdir()) == ["config.yaml", "dataset"]  # no temporary folder, no lock
    assert files(expert) == expert_files
