"""scripts/bench_updates.py --quick end to end (a few seconds): every variant's row of the update table,
measured or with the reason it was not (no torch.compile under --quick, no CUDA graphs without a GPU),
and the rows of the encoder, LSTM-step and collection tables. No timing assertions."""

from __future__ import annotations

from conftest import load_script


def cells(out: str, first: str) -> list[str]:
    line = next((line for line in out.splitlines() if line.startswith(f"| {first} |")), None)
    assert line is not None, f"no row for {first!r} in:\n{out}"
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def test_quick_run_prints_every_variant_row(capsys):
    bench = load_script("bench_updates")
    bench.main(["--quick", "--preset", "pendulum_td3"])  # TD3Loss takes deactivate_vmap: that row is measured too
    out = capsys.readouterr().out

    assert "### pendulum_td3, batch" in out
    for variant in (bench.FAST, bench.STOCK, bench.NO_VMAP):
        row = cells(out, variant)
        float(row[1]), float(row[2].rstrip("x")), float(row[3].rstrip("x"))  # ms/update and both ratios are numbers
    for variant in (bench.STOCK_COMPILED, bench.FAST_COMPILED):
        assert cells(out, variant)[-1].startswith("skipped: --quick")
    assert cells(out, bench.CUDAGRAPHS)[-1].startswith("skipped")  # --quick, or no GPU, or the agent on the CPU

    assert float(cells(out, "nips convs, downsample 2")[-1].rstrip("x")) > 0  # FramePool vs nn.AvgPool2d
    assert cells(out, "nips convs, LSTM 128")  # StepLSTMModule vs LSTMModule
    for policy in ("fast=true: CategoricalSampler", "fast=false: ProbabilisticActor"):
        assert float(cells(out, policy)[1].replace(",", "")) > 0  # collection frames/s


def test_ddpg_has_no_deactivate_vmap_row(capsys):
    bench = load_script("bench_updates")
    bench.main(["--quick", "--preset", "pendulum_ddpg", "--sections", "updates"])
    out = capsys.readouterr().out
    assert cells(out, bench.NO_VMAP)[-1].startswith("n/a: TorchRL 0.14.1's DDPGLoss has no deactivate_vmap")
    assert float(cells(out, bench.FAST)[1]) > 0 and float(cells(out, bench.STOCK)[1]) > 0
