"""docs/python.md's code blocks, executed in order as a notebook would (unified.compose / run / load), and the
API's result, interrupt and errors."""

from __future__ import annotations

import re
import signal

import pytest

from conftest import ROOT

PAGE = ROOT / "docs" / "python.md"
TINY_PPO = ["env=cartpole", "algo=ppo", "train.frames=512", "eval.every=0", "progress=none"]


def code_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", PAGE.read_text(), re.MULTILINE | re.DOTALL)


def test_the_page_runs_as_written(tmp_path, monkeypatch, capsys):
    blocks = code_blocks()
    assert len(blocks) >= 6
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(PAGE), "exec"), namespace)
    out = capsys.readouterr().out
    assert "ppo" in out and "algo.lr" in out  # the composed config, and the refused lr's one line
    assert "another run_dir" in out and "hydra.run.dir" not in out  # the taken folder, in this API's terms
    assert (tmp_path / "runs" / "ppo" / "summary.json").is_file()
    assert (tmp_path / "runs" / "ppo_curve.png").stat().st_size > 0
    assert (tmp_path / "runs" / "ppo" / "replay.rrd").is_file()
    assert not (tmp_path / "runs" / "bad").exists()  # a refused run leaves no folder
    assert namespace["evaluated"].summary["evaluation"]["episodes"] == 5


def test_run_returns_the_folder_summary_and_curves_and_load_gives_the_same(tmp_path, monkeypatch):
    import unified

    monkeypatch.chdir(tmp_path)
    result = unified.run(TINY_PPO)
    (folder,) = (tmp_path / "outputs").glob("*/*_cartpole_ppo")
    assert result.run_dir.resolve() == folder.resolve() and result.summary["frames"] == 512
    assert list(result.updates["frames"])[-1] == 512 and "loss_objective" in result.updates.columns
    again = unified.load(folder)
    assert again.summary == result.summary and again.config == result.config
    assert again.updates.equals(result.updates)


def test_ctrl_c_raises_a_keyboard_interrupt_that_continues_the_run(tmp_path, monkeypatch):
    import os

    import unified
    from unified.api import RunInterrupted
    from unified.loop.experiment import Experiment

    monkeypatch.chdir(tmp_path)
    save = Experiment.save

    def ctrl_c_after_first_checkpoint(self, *args, **kwargs):
        out = save(self, *args, **kwargs)
        if self.frames == 512:  # the first batch's checkpoint
            os.kill(os.getpid(), signal.SIGINT)  # a notebook's stop button: SIGINT to the kernel
        return out

    overrides = [*TINY_PPO, "train.frames=1536", "checkpoint.every=512"]  # batches of 512 frames
    with monkeypatch.context() as m:
        m.setattr(Experiment, "save", ctrl_c_after_first_checkpoint)
        with pytest.raises(KeyboardInterrupt) as info:
            unified.run(overrides, run_dir="run")
    stopped = info.value
    assert isinstance(stopped, RunInterrupted) and stopped.run_dir.name == "run" and stopped.frames < 1536
    assert "resume=true" in str(stopped) and "run_dir='run'" in str(stopped) and "hydra" not in str(stopped)
    assert unified.load("run").summary is None  # not finished
    assert stopped.resume().summary["frames"] == 1536


def test_unknown_attributes_are_still_errors():
    import unified

    with pytest.raises(AttributeError):
        unified.no_such_function  # noqa: B018
