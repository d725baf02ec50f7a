"""PPO's update with TorchRL's ClipPPOLoss against the same update with unified.fast's FastClipPPOLoss.

At the settings of scripts/matched_cases.py's PPO cases (unified's side of them: scripts/bench_matched.py's
`ours_overrides`), an `Experiment` builds the PPO agent and collects one batch from its env. The agent is
deep-copied and the copy's loss adopted by `FastClipPPOLoss`; both then run from the same weights:

  - `loss`: one ClipPPOLoss forward + backward on a minibatch of the case's size (of the batch after GAE);
  - `update`: the whole `PPO.update` (GAE, `epochs` x `minibatches` gradient steps) on a copy of the batch; with
    `fast+select` also the change proposed for unified/algorithms/ppo.py's `_minibatches`: the flattened batch
    `select`ed to `FastClipPPOLoss.minibatch_keys()` before it is indexed (set on a deep copy of the agent here);
    `-diag`: the loss's `diagnostics` off (no clip_fraction, kl_approx, ESS, max_ratio, mean_ratio, which
    PPO.update does not read).

Both are checked first to give the same losses (one update each from the same seed, and the parameters after
it). Timings are interleaved rounds (scripts/timing.py, the order reversed every other round); each ratio is
fast / stock, the median over rounds of the per-round ratio. With --profile, cProfile of one update per variant
(the functions with the most own time).

    .venv/bin/python scripts/bench_ppo_update.py                       # both cases: a few minutes on 2 busy cores
    .venv/bin/python scripts/bench_ppo_update.py --cases ppo_cartpole --repeats 5
    .venv/bin/python scripts/bench_ppo_update.py --profile --repeats 0 # where an update's time goes
"""

from __future__ import annotations

import argparse
import copy
import cProfile
import io
import pstats
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import torch  # noqa: E402
from bench_matched import SEED, ours_overrides  # noqa: E402

from matched_cases import CASES  # noqa: E402
from timing import interleaved, ratio  # noqa: E402

PPO_CASES = ("ppo_halfcheetah", "ppo_cartpole")


def agents_and_batch(case: dict, run_dir: Path):
    """The case's PPO agent as a run builds it (stock ClipPPOLoss), a deep copy whose loss FastClipPPOLoss
    adopted, and one batch [num_envs, T] collected by the agent's policy."""
    from unified.config.schemas import compose_config
    from unified.fast.ppo_loss import FastClipPPOLoss
    from unified.loop.experiment import Experiment

    experiment = Experiment(compose_config([*ours_overrides(case, SEED), "fast=false"]), run_dir)  # stock modules
    collector = experiment.make_collector()
    batches = iter(collector)
    batch = next(batches)
    batches.close()
    collector.shutdown()
    stock = experiment.algo
    fast = copy.deepcopy(stock)
    if not FastClipPPOLoss.takes(fast.loss):
        raise SystemExit(f"FastClipPPOLoss does not take this case's loss: {case}")
    FastClipPPOLoss.adopt(fast.loss)
    return stock, fast, batch


def check_same(stock, fast, batch) -> float:
    """One update of each from the same seed (on copies, the agents left as they were): the largest relative
    difference of the logged losses and of the parameters after it."""
    worst = 0.0
    results = []
    for algo in (stock, fast):
        algo = copy.deepcopy(algo)
        torch.manual_seed(0)
        logs = algo.update(batch.clone())
        results.append((logs, [p.detach().clone() for p in algo.loss.parameters()]))
    (logs_a, params_a), (logs_b, params_b) = results
    for key in logs_a:
        worst = max(worst, abs(logs_a[key] - logs_b[key]) / max(abs(logs_a[key]), 1e-8))
    for a, b in zip(params_a, params_b):
        worst = max(worst, float(((a - b).abs().max() / a.abs().max().clamp_min(1e-8))))
    return worst


def loss_step(algo, minibatch) -> Callable[[], None]:
    """One loss forward and backward (no optimiser step), as one minibatch of the update runs it."""
    params = list(algo.loss.parameters())

    def step():
        for p in params:
            p.grad = None
        out = algo.loss(minibatch)
        (out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", torch.zeros(()))).backward()

    return step


def timed(step: Callable[[], None], count: int) -> float:
    start = time.perf_counter()
    for _ in range(count):
        step()
    return (time.perf_counter() - start) / count


def update_slice(algo, batch, count: int) -> float:
    """Seconds per `algo.update`, over `count` updates, each on a fresh copy of `batch` (the copy not timed)."""
    total = 0.0
    for _ in range(count):
        data = batch.clone()
        start = time.perf_counter()
        algo.update(data)
        total += time.perf_counter() - start
    return total / count


def profile_update(algo, batch, lines: int, sort: str = "tottime") -> str:
    data = batch.clone()
    profiler = cProfile.Profile()
    profiler.enable()
    algo.update(data)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats(sort).print_stats(lines)
    return out.getvalue()


def without_diagnostics(algo):
    """A deep copy of `algo` whose FastClipPPOLoss leaves out the logging-only entries PPO.update does not read."""
    algo = copy.deepcopy(algo)
    algo.loss.diagnostics = False
    return algo


def with_selected_minibatches(algo):
    """`algo` (a deep copy) whose PPO._minibatches first selects the flattened batch to its loss's `minibatch_keys`,
    the change to unified/algorithms/ppo.py this measures (the same permutation, the same minibatch entries)."""
    algo = copy.deepcopy(algo)

    def minibatches(batch):
        flat = batch.reshape(-1).select(*algo.loss.minibatch_keys(), strict=False)
        for idx in torch.randperm(flat.shape[0], device=flat.device).chunk(algo.cfg.minibatches):
            yield flat[idx]

    algo._minibatches = minibatches
    return algo


def median_line(label: str, slices: list, unit: float, unit_name: str, per: int = 1) -> str:
    """`label`: each variant's median slice and its median per-round ratio to the first (the stock one)."""
    names = list(slices)
    base = slices[names[0]]
    parts = [f"{name} {statistics.median(v) * unit / per:.0f} {unit_name}" for name, v in slices.items()]
    ratios = [f"{name}/{names[0]} {ratio(slices[name], base):.3f}" for name in names[1:]]
    return f"{label}: {', '.join(parts)}; {', '.join(ratios)}"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", default=list(PPO_CASES), choices=PPO_CASES)
    parser.add_argument("--repeats", type=int, default=7, help="interleaved rounds of each timing")
    parser.add_argument("--loss-steps", type=int, default=200, help="loss forward+backward calls per slice")
    parser.add_argument("--updates", type=int, default=2, help="whole updates per slice")
    parser.add_argument("--profile", action="store_true", help="cProfile one update of each variant")
    parser.add_argument("--profile-lines", type=int, default=25)
    args = parser.parse_args(argv)

    print(f"torch {torch.__version__}; medians of {args.repeats} interleaved rounds, ratios the median per-round ratio")
    for name in args.cases:
        case = CASES[name]
        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp) / "run").mkdir()
            stock, fast, batch = agents_and_batch(case, Path(tmp) / "run")
        selected = with_selected_minibatches(fast)
        lean = without_diagnostics(selected)
        algos = {"stock": stock, "fast": fast, "fast+select": selected, "fast+select-diag": lean}
        cfg = stock.cfg
        steps = cfg.epochs * cfg.minibatches
        print(
            f"\n## {name}: batch {list(batch.shape)}, {cfg.epochs} epochs x {cfg.minibatches} minibatches of "
            f"{batch.numel() // cfg.minibatches}; {torch.get_num_threads()} thread(s)"
        )
        for label, algo in (("fast", fast), ("fast+select", selected), ("fast+select-diag", lean)):
            difference = check_same(stock, algo, batch)
            print(
                f"{label}: largest relative difference to stock of one update's logged losses and parameters: "
                f"{difference:.2e}"
            )
        if args.repeats:
            with torch.no_grad():
                prepared = batch.clone()
                stock.advantage(prepared)
            minibatch = prepared.reshape(-1)[torch.randperm(batch.numel())[: batch.numel() // cfg.minibatches]]
            steps_of = {
                "stock": loss_step(stock, minibatch),
                "fast": loss_step(fast, minibatch),
                "fast-diag": loss_step(without_diagnostics(fast), minibatch),
            }
            for step in steps_of.values():
                timed(step, 20)  # warm-up
            slices = interleaved(lambda step: timed(step, args.loss_steps), list(steps_of.values()), args.repeats)
            print(median_line("loss forward+backward", dict(zip(steps_of, slices)), 1e6, "us"))
            for algo in algos.values():
                update_slice(algo, batch, 1)  # warm-up
            slices = interleaved(
                lambda algo: update_slice(algo, batch, args.updates), list(algos.values()), args.repeats
            )
            print(median_line("PPO.update", dict(zip(algos, slices)), 1e3, "ms"))
            print(median_line("  per gradient step", dict(zip(algos, slices)), 1e6, "us", per=steps))
        if args.profile:
            for label, algo in algos.items():
                update_slice(algo, batch, 1)
                print(f"\n### cProfile of one update, {label} ({steps} gradient steps)\n")
                print(profile_update(algo, batch, args.profile_lines))


if __name__ == "__main__":
    main()
