"""scripts/bench_thesis.py's imitation-learning rows: built from a given --dataset (or recorded from
a given --expert), printed in the table with their share of the demonstrations, reused on rerun;
bad input is one line and exit status 2. Tiny budgets: a tiny expert, a small dataset, 4096-frame runs
(one 1000-step window per env stream)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from conftest import TINY, load_script, run_config

RECORD_FRAMES = 4000  # 2 envs: two 1000-step windows per stream, so the dataset has an average window


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """A (poor) PPO expert on the seed-protocol CartPole of Table 5 and a small dataset of it."""
    root = tmp_path_factory.mktemp("bench_il")
    base = ["env=cartpole_seed", "algo=ppo", "env.num_envs=4"]
    run_config([*base, *TINY], root / "expert")
    recorded = run_config(
        [
            *base,
            "env.num_envs=2",
            "mode=record",
            f"checkpoint.load={root / 'expert'}",
            f"record.frames={RECORD_FRAMES}",
            "progress=none",
        ],
        root / "record",
    )
    return root, root / "expert", Path(recorded["dataset"])


def row(out: str, algo: str) -> list[str]:
    line = next(line for line in out.splitlines() if line.startswith(f"| {algo} |"))
    return [cell.strip() for cell in line.strip("|").split("|")]


def test_il_rows_are_built_from_a_given_dataset_and_reused(demo, tmp_path, capsys):
    _, _, dataset = demo
    bench = load_script("bench_thesis")
    args = [
        "--table",
        "5",
        "--tuned",
        "--frames",
        "4096",
        "--seeds",
        "1",
        "--algos",
        "gail",
        "gail_without_bc",
        "--dataset",
        str(dataset),
        "--out",
        str(tmp_path),
    ]
    results = bench.main(args)
    out = capsys.readouterr().out
    for algo in ("gail", "gail_without_bc"):
        cells = row(out, algo)
        assert cells[1] == "1" and cells[2] != "-"  # built: one seed, a max reward
        assert cells[8].startswith(
            {"gail": "750 / 1 / 50.2", "gail_without_bc": "400 / 75 / 97.3"}[algo]
        )  # the thesis's numbers
        assert cells[10].endswith("%")  # max reward over the dataset's average window
        run = tmp_path / algo / "seed0"
        cfg = OmegaConf.load(run / "config.yaml")
        assert cfg.algo.name == "gail" and Path(cfg.algo.dataset) == dataset.resolve()
        assert cfg.algo.bc_warmstart == (algo == "gail")
        assert cfg.env.num_envs == 4 and cfg.algo.lr == 2.5e-3  # the tuned preset
        summary = json.loads((run / "summary.json").read_text())
        share = summary["demonstrations"]["max_reward_share"]
        assert results[algo]["aggregate"]["max_reward_share"] == pytest.approx(share)
        assert cells[10] == f"{100 * share:.1f}%"
        assert not (run / "checkpoints").exists()
    assert f"Demonstrations of the imitation rows: {dataset}" in out and f"{RECORD_FRAMES} interactions" in out
    assert "Table 4" in out  # the thesis's dataset beside ours
    saved = json.loads((tmp_path / "results.json").read_text())
    assert (
        saved["demonstrations"]["dataset"] == str(dataset)
        and saved["demonstrations"]["info"]["frames"] == RECORD_FRAMES
    )
    assert (tmp_path / "table5.png").is_file()
    bench.main(args)  # again: every run reused
    captured = capsys.readouterr()
    assert captured.err.count("(reused)") == 2 and row(captured.out, "gail") == row(out, "gail")


def test_il_rows_record_their_dataset_from_a_given_expert(demo, tmp_path, capsys):
    _, expert, _ = demo
    bench = load_script("bench_thesis")
    args = [
        "--table",
        "5",
        "--tuned",
        "--frames",
        "4096",
        "--seeds",
        "1",
        "--algos",
        "gail_without_bc",
        "--expert",
        str(expert),
        "--record-frames",
        "4000",
        "--out",
        str(tmp_path),
    ]
    bench.main(args)
    out = capsys.readouterr().out
    dataset = tmp_path / "dataset" / "dataset"
    info = json.loads((dataset / "dataset.json").read_text())
    assert (info["env"], info["frames"], info["demonstrator"]) == ("cartpole_seed", 4000, "ppo")
    assert Path(info["checkpoint"]).resolve() == expert.resolve()
    assert row(out, "gail_without_bc")[10].endswith("%")
    assert (
        Path(OmegaConf.load(tmp_path / "gail_without_bc" / "seed0" / "config.yaml").algo.dataset) == dataset.resolve()
    )
    bench.main(args)
    assert "dataset (reused)" in capsys.readouterr().err


def _refused(bench, capsys, *args: str) -> str:
    with pytest.raises(SystemExit) as exc:
        bench.main(list(args))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_bad_il_input_is_one_line_and_exit_2(demo, tmp_path, capsys):
    root, expert, dataset = demo
    bench = load_script("bench_thesis")
    common = ["--frames", "256", "--seeds", "1", "--out", str(tmp_path / "out")]
    assert "no such file" in _refused(
        bench, capsys, "--table", "5", "--algos", "gail", "--dataset", str(tmp_path / "missing"), *common
    )
    assert "no dataset there" in _refused(
        bench, capsys, "--table", "5", "--algos", "gail", "--dataset", str(tmp_path), *common
    )
    err = _refused(bench, capsys, "--table", "8", "--tuned", "--algos", "gail", "--dataset", str(dataset), *common)
    assert "recorded on env=cartpole_seed" in err and "ballbalance" in err
    err = _refused(bench, capsys, "--table", "8", "--tuned", "--algos", "dagger", "--expert", str(expert), *common)
    assert "trained on env=cartpole_seed" in err
    assert "no checkpoint" in _refused(
        bench, capsys, "--table", "8", "--algos", "gail", "--expert", str(tmp_path), *common
    )
    err = _refused(bench, capsys, "--table", "10", "--tuned", "--algos", "gail", *common)
    assert "--expert" in err and "--dataset" in err and "40 min" in err
    assert "not both" in _refused(
        bench, capsys, "--table", "5", "--algos", "gail", "--dataset", str(dataset), "--expert", str(expert), *common
    )
    assert not any((tmp_path / "out").glob("gail*"))  # refused before any run
