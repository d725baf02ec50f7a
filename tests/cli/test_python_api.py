"""docs/python.md's code blocks, executed in order as a notebook would (unified.compose / run / load)."""

from __future__ import annotations

import re

import pytest

from conftest import ROOT

PAGE = ROOT / "docs" / "python.md"


def code_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", PAGE.read_text(), re.MULTILINE | re.DOTALL)


def test_the_page_runs_as_written(tmp_path, monkeypatch, capsys):
    blocks = code_blocks()
    assert len(blocks) >= 4
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(PAGE), "exec"), namespace)
    out = capsys.readouterr().out
    assert "ppo" in out and "algo.lr" in out  # the composed config, and the refused lr's one line
    assert (tmp_path / "runs" / "ppo" / "summary.json").is_file()
    assert not (tmp_path / "runs" / "bad").exists()  # a refused run leaves no folder


def test_run_without_a_folder_names_one_as_the_cli_does(tmp_path, monkeypatch):
    import unified

    monkeypatch.chdir(tmp_path)
    summary = unified.run(["env=cartpole", "algo=ppo", "train.frames=512", "eval.every=0", "progress=none"])
    (folder,) = (tmp_path / "outputs").glob("*/*_cartpole_ppo")
    assert summary["frames"] == 512 and (folder / "summary.json").is_file()


def test_unknown_attributes_are_still_errors():
    import unified

    with pytest.raises(AttributeError):
        unified.no_such_function  # noqa: B018
