"""The thesis's experiments as presets (conf/experiment/thesis_*.yaml) and their benchmark runner.

Every thesis_<env>_<algo>[_tuned] preset composes with its env and algorithm and the wall-clock
budget of its table (unified/metrics/thesis_results.csv); every row of the thesis's tables (RL and
imitation) has both presets; scripts/bench_thesis.py prints its table and draws its curves (one tiny
run; its imitation rows: tests/benchmarks/test_bench_thesis.py).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from unified.metrics.thesis import result_rows

from conftest import CONF, compose_config, load_script

IMITATION = {"gail", "gail_without_bc", "dagger", "bc"}  # rows that learn from algo.dataset
ENVS = ("cartpole_seed", "ballbalance", "halfcheetah", "catch", "driving")
NETWORK_OF = {
    "reinforce_lstm": ("reinforce", "lstm"),
    "gail_without_bc": ("gail", None),
}  # a table row that is an algo (+ network)


thesis_rows = result_rows  # the thesis's Tables 5-11, in its order


def presets() -> list[str]:
    return sorted(p.stem for p in (Path(CONF) / "experiment").glob("thesis_*.yaml"))


def parse(preset: str) -> tuple[str, str, bool]:
    """thesis_<env>_<algo>[_tuned] -> (env, table algorithm, tuned)."""
    rest = preset.removeprefix("thesis_")
    tuned = rest.endswith("_tuned")
    rest = rest.removesuffix("_tuned")
    env = next(e for e in ENVS if rest.startswith(e + "_"))
    return env, rest[len(env) + 1 :], tuned


def test_every_row_of_the_thesis_tables_has_both_presets():
    have = set(presets())
    for row in thesis_rows():
        name = f"thesis_{row['env']}_{row['algorithm']}"
        assert {name, name + "_tuned"} <= have, f"Table {row['table']} {row['algorithm']}: missing {name}[_tuned].yaml"


@pytest.mark.parametrize("preset", presets())
def test_thesis_preset_composes_with_its_env_algo_and_budget(preset):
    env, table_algo, tuned = parse(preset)
    rows = [r for r in thesis_rows() if (r["env"], r["algorithm"]) == (env, table_algo)]
    assert len(rows) == 1, f"{preset}: no row of {env}/{table_algo} in thesis_results.csv"
    algo, network = NETWORK_OF.get(table_algo, (table_algo, None))
    cfg = compose_config([f"experiment={preset}"])
    assert (cfg.env.name, cfg.algo.name) == (env, algo)
    if network:
        assert cfg.network.name == network
    if table_algo in IMITATION:  # learns from the dataset the bench passes (algo.dataset=)
        assert cfg.algo.dataset is None
        assert cfg.algo.bc_warmstart == (table_algo != "gail_without_bc") if algo == "gail" else True
    assert cfg.train.seconds == float(rows[0]["budget_s"])  # the table's wall-clock budget
    # ... and a frame budget in the preset that never binds before it
    assert OmegaConf.load(Path(CONF) / "experiment" / f"{preset}.yaml").train.frames >= 100_000_000
    if not tuned:
        assert cfg.env.num_envs == 1, "the thesis ran one env"


def test_composed_thesis_preset_keeps_its_frame_budget():
    assert compose_config(["experiment=thesis_cartpole_seed_ppo"]).train.frames >= 100_000_000


def test_thesis_presets_carry_the_thesis_values():
    """Spot checks against section 4's text."""
    cfg = compose_config(["experiment=thesis_cartpole_seed_dqn"])
    assert (cfg.algo.lr, cfg.algo.batch_size, cfg.algo.learning_starts, cfg.algo.target_network) == (
        1e-4,
        50,
        500,
        False,
    )
    assert (list(cfg.network.hidden), cfg.network.activation, cfg.env.frame_stack) == ([512], "relu", 3)
    cfg = compose_config(["experiment=thesis_catch_ppo"])
    assert (cfg.algo.lr, cfg.algo.gamma, cfg.algo.clip_epsilon, cfg.algo.steps_per_batch) == (5e-5, 0.995, 0.10, 50)
    cfg = compose_config(["experiment=thesis_halfcheetah_ddpg"])
    assert (cfg.algo.lr, cfg.algo.critic_lr, cfg.algo.batch_size, list(cfg.network.hidden)) == (
        1e-4,
        1e-3,
        128,
        [128, 200],
    )
    cfg = compose_config(["experiment=thesis_catch_reinforce_lstm"])
    assert (cfg.network.num_layers, cfg.network.hidden_size, cfg.env.frame_stack) == (2, 128, 1)


def test_bench_thesis_prints_the_table_and_draws_the_curves(tmp_path, capsys):
    bench = load_script("bench_thesis")
    bench.main(["--table", "5", "--frames", "1024", "--seeds", "1", "--algos", "ppo", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "Thesis Table 5" in out
    ppo = next(line for line in out.splitlines() if line.startswith("| ppo |"))
    assert "750 / 19 / 23.6 / 1.2" in ppo  # the thesis's numbers beside ours
    assert ppo.endswith("| - |")  # no share of demonstrations for an RL row
    png = tmp_path / "table5.png"
    assert png.is_file() and png.stat().st_size > 0 and str(png) in out
    run = tmp_path / "ppo" / "seed0"
    assert (run / "metrics.csv").is_file() and (run / "summary.json").is_file()
    assert not (run / "checkpoints").exists()
    assert OmegaConf.load(run / "config.yaml").train.frames == 1024
    assert (tmp_path / "table.md").read_text().strip() in out


def test_bench_thesis_budgets_by_the_wall_clock_unless_given_frames():
    from argparse import Namespace

    bench = load_script("bench_thesis")
    # the wall clock binds, never the frames: --seconds, or the preset's thesis budget when neither is given
    # (only the override lists bench_thesis builds are compared here: nothing trains, no clock is read)
    assert bench.budget_overrides(Namespace(frames=None, seconds=1.0)) == [
        f"train.frames={bench.FRAMES}",
        "train.seconds=1.0",
    ]
    assert bench.budget_overrides(Namespace(frames=None, seconds=None)) == [f"train.frames={bench.FRAMES}"]
    assert bench.budget_overrides(Namespace(frames=512, seconds=None)) == ["train.frames=512", "train.seconds=null"]
