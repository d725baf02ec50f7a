"""scripts/bench_matched.py --quick end to end against the vendored CleanRL peer (SB3 is the bench extra,
not installed for the tests): every phase row of an on-policy and an off-policy case, with a ratio. No
timing assertions."""

from __future__ import annotations

from conftest import load_script


def test_quick_run_prints_every_phase_with_a_ratio(capsys):
    bench = load_script("bench_matched")
    bench.main(
        [
            "--quick",
            "--markdown",
            "--pairs",
            "1",
            "--sides",
            "unified",
            "CleanRL",
            "--cases",
            "ppo_cartpole",
            "dqn_cartpole",
        ]
    )
    rows = {
        tuple(cell.strip() for cell in line.strip("|").split("|")[:2]): line
        for line in capsys.readouterr().out.splitlines()
    }
    expected = [("ppo_cartpole", phase) for phase in ("collection", "updates", "whole loop")]
    expected += [("dqn_cartpole", phase) for phase in ("random phase", "collection", "updates", "whole loop")]
    for key in expected:
        cells = [cell.strip() for cell in rows[key].strip().strip("|").split("|")]
        assert float(cells[2].replace(",", "")) > 0 and float(cells[3].rstrip("x")) > 0, rows[key]


def test_the_sides_take_the_same_settings():
    """unified's command line carries every neutral setting of a case (none left at a preset's default)."""
    bench = load_script("bench_matched")
    from matched_cases import CASES

    ppo = " ".join(bench.ours_overrides(CASES["ppo_cartpole"], 0))
    for needle in (
        "env.id=CartPole-v1",
        "env.num_envs=8",
        "network.hidden=[64,64]",
        "network.activation=tanh",
        "algo.lr=0.0003",
        "algo.steps_per_batch=32",
        "algo.epochs=10",
        "algo.minibatches=4",
        "algo.lmbda=0.95",
        "threads=1",
    ):
        assert needle in ppo, needle
    dqn = " ".join(bench.ours_overrides(CASES["dqn_cartpole"], 0))
    # SB3 copies the target every 10 env steps during its 256-step collection: 25.6 copies per 128 gradient steps
    for needle in (
        "algo.updates_per_batch=128",
        "algo.steps_per_batch=256",
        "algo.target_update_interval=5",
        "algo.batch_size=64",
    ):
        assert needle in dqn, needle
