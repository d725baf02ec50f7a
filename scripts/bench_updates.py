"""unified's hand-written fast paths (`fast=true`) against what TorchRL offers instead, timed on this machine.

Why: on 2 CPU cores an off-policy run's speed is mostly its updates (one per frame in the DDPG
presets), and TorchRL's losses spend much of each one swapping parameter sets in and out of the
modules (and, for the twin critics of TD3 and SAC, vmapping over tensordicts). This times a whole
update (replay sample, loss, backward, Adam, soft target update; TD3's with the actor's part) of a
DDPG, TD3 or SAC preset in these variants, each on its own agent built by `Experiment` from the
preset's config, all loaded with the same weights and sampling the same replay buffer:

  - `fast=true`: unified's losses (unified/fast/losses.py: FastDDPGLoss / FastTD3Loss / FastSACLoss and
    ForeachSoftUpdate), as a run with fast=true builds them;
  - `fast=false`: TorchRL's DDPGLoss / TD3Loss / SACLoss and SoftUpdate, as a run with fast=false
    builds them;
  - `fast=false + deactivate_vmap`: the same with the loss built with `deactivate_vmap=True` (a
    Python loop over the critics instead of vmap), where the TorchRL class takes it (TD3Loss and
    SACLoss; DDPGLoss has no vmap and no such argument: n/a);
  - `fast=false + torch.compile` and `fast=true + torch.compile`: the update function (loss,
    backward, optimiser steps, soft update) wrapped in `torch.compile`, as TorchRL's
    sota-implementations (sac.py: `update(sampled_tensordict)`, compiled with mode "reduce-overhead"
    unless CUDA graphs are on, the replay sample outside); the first compiled call's time (the
    compilation) is reported apart, the steady state after a warm-up;
  - `fast=false + compile + CudaGraphModule`: sota's `--compile.cudagraphs` (compile mode "default",
    then tensordict's `CudaGraphModule(update, warmup=5)`), only with `--device cuda` on a machine
    where `torch.cuda.is_available()`; otherwise the row says it was skipped and why.

The eager variants are interleaved, each the median of --repeats slices of --updates updates;
ratios are against `fast=false` and `fast=true` of the same slices. Each compiled variant is timed
in a phase of its own, after `torch._dynamo.reset()`, interleaved with fresh slices of `fast=true`
and `fast=false`, and its ratios are against those (two compiled updates in one process share
dynamo's caches of the code both run and slow each other down). After the table, the soft target
update alone: `ForeachSoftUpdate.step()` against TorchRL's `SoftUpdate.step()` over the same loss.

Then the acting paths of unified.fast.acting, each against the stock module the same network
builds with fast=false (the same weights, outputs checked equal; interleaved, medians): the Catch
presets' CNN (nips convs on frames pooled 2x2) on 128 uint8 frames with `FramePool` and with
`nn.AvgPool2d`; one collection step of the Catch REINFORCE+LSTM policy (4 envs) with
`StepLSTMModule` and with TorchRL's `LSTMModule`. Last, collection frames/s of the CartPole PPO
preset's collector (`Experiment.make_collector()`) for
its fast=true policy (`CategoricalSampler`) and its fast=false one (TorchRL's ProbabilisticActor).

    .venv/bin/python scripts/bench_updates.py  # HalfCheetah DDPG, batches 100 and 256: 2.5-7 min on 2 busy cores
    .venv/bin/python scripts/bench_updates.py --preset halfcheetah_sac --batch-sizes 256
    .venv/bin/python scripts/bench_updates.py --preset pendulum_td3 --batch-sizes 128
    # seconds: every row, tiny slices, no compile
    .venv/bin/python scripts/bench_updates.py --quick --preset pendulum_ddpg
"""

from __future__ import annotations

import argparse
import functools
import itertools
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Callable, Optional
from unittest import mock

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripts/timing.py

import torch  # noqa: E402
from torchrl.objectives import DDPGLoss, SACLoss, TD3Loss  # noqa: E402

from timing import interleaved, ratio  # noqa: E402

REFERENCE = {"ddpg": DDPGLoss, "sac": SACLoss, "td3": TD3Loss}  # the TorchRL loss each of ours rewrites

FAST, STOCK, NO_VMAP = "fast=true", "fast=false", "fast=false + deactivate_vmap"
STOCK_COMPILED, FAST_COMPILED, CUDAGRAPHS = (
    "fast=false + torch.compile",
    "fast=true + torch.compile",
    "fast=false + compile + CudaGraphModule",
)
VARIANTS = (FAST, STOCK, NO_VMAP, STOCK_COMPILED, FAST_COMPILED, CUDAGRAPHS)
KEYS = dict(zip(("fast", "stock", "novmap", "compile-stock", "compile-fast", "cudagraphs"), VARIANTS))  # --variants


def takes_deactivate_vmap(loss_class: type) -> bool:
    import inspect

    return "deactivate_vmap" in inspect.signature(loss_class.__init__).parameters


@contextmanager
def stock_loss_built_with(algo_name: str, **kwargs):
    """While active, the algorithm's module builds its TorchRL loss with these extra arguments (fast=false only)."""
    from unified.algorithms import ALGORITHMS

    module = sys.modules[ALGORITHMS[algo_name].target.__module__]
    loss_class = REFERENCE[algo_name]
    with mock.patch.object(module, loss_class.__name__, functools.partial(loss_class, **kwargs)):
        yield


def fill_buffer(experiment, batches: int = 8, frames: int = 256) -> None:
    """`batches` x `frames` transitions of the untrained policy into the experiment's replay buffer."""
    from torchrl.collectors import Collector

    algo = experiment.algo
    collector = Collector(
        experiment.env,
        algo.collect_policy,
        frames_per_batch=frames,
        total_frames=-1,
        device=algo.device,
        auto_register_policy_transforms=False,
    )
    batches_of = iter(collector)
    for _ in range(batches):
        experiment.replay_buffer.extend(next(batches_of).reshape(-1))
    collector.shutdown()


def update_of(algo) -> Callable:
    """One whole update on a sampled batch, as the algorithm's loop does it (TD3: the actor's step included)."""

    def update(sampled_tensordict):
        algo._gradient_step(algo.loss_terms(sampled_tensordict, True))
        algo.target_updater.step()

    return update


class Variant:
    """One way of running the update; `step(sample)` runs it, `note` says how it was set up (or why not)."""

    def __init__(self, name: str, step: Optional[Callable] = None, note: str = "", fast: bool = True):
        self.name, self.step, self.note, self.fast = name, step, note, fast
        self.compile_s: Optional[float] = None
        self.ms: Optional[float] = None  # median ms per update
        self.vs_stock = self.vs_fast = 1.0  # against fast=false and fast=true of its phase: medians of per-round ratios


def compile_counters() -> tuple[int, int]:
    from torch._dynamo.utils import counters

    return sum(counters["graph_break"].values()), counters["stats"]["unique_graphs"]


def compiled(variant: Variant, algo, sample: Callable, mode: str, cudagraphs: bool = False) -> None:
    """variant.step <- torch.compile of algo's update (then CudaGraphModule), timing its first calls
    (the compilation) and checking that the compiled calls still train every network."""
    update = update_of(algo)
    try:
        breaks, graphs = compile_counters()
        update(sample())  # sota's compile_with_warmup(warmup=1): one eager call first
        fn = torch.compile(update, mode=mode)
        if cudagraphs:
            from tensordict.nn import CudaGraphModule

            fn = CudaGraphModule(fn, in_keys=[], out_keys=[], warmup=5)
        before = {name: params[0].detach().clone() for name, params in algo.params.items()}
        start = time.perf_counter()
        for _ in range(7 if cudagraphs else 1):  # CudaGraphModule: 5 warm-up calls, then the capture
            if cudagraphs:
                torch.compiler.cudagraph_mark_step_begin()
            fn(sample())
        synchronize()
        variant.compile_s = time.perf_counter() - start
        new_breaks, new_graphs = compile_counters()
        variant.note = f"mode={mode}; {new_graphs - graphs} graphs, {new_breaks - breaks} graph breaks"
        frozen = [name for name, params in algo.params.items() if torch.equal(params[0].detach(), before[name])]
        if frozen:
            variant.note += f"; WARNING: the compiled update left {', '.join(frozen)} unchanged"
        if cudagraphs:

            def step(batch):
                torch.compiler.cudagraph_mark_step_begin()
                fn(batch)

            variant.step = step
        else:
            variant.step = fn
    except Exception as error:  # recorded, not fatal: the other variants still run
        first = str(error).strip().splitlines()[0] if str(error).strip() else ""
        variant.note = f"failed: {type(error).__name__}: {first[:160]}"
        variant.step = None


def synchronize() -> None:
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        torch.cuda.synchronize()


def time_slice(step: Callable, sample: Callable, updates: int) -> float:
    """ms per update (the replay sample included)."""
    synchronize()
    start = time.perf_counter()
    for _ in range(updates):
        step(sample())
    synchronize()
    return (time.perf_counter() - start) / updates * 1e3


def bench_updates(args, batch_size: int) -> tuple[list[Variant], tuple]:
    """The update variants of one batch size. The eager ones are timed together, interleaved; each
    compiled one in a phase of its own (after `torch._dynamo.reset()`), interleaved with fresh slices
    of fast=true and fast=false, its ratios against those: two compiled updates in one process share
    dynamo's caches of the code both run (the update loop, Adam's step, tensordict's methods), and
    their guards and recompilations slow each other (TD3 here: 9x slower than either alone)."""
    from unified.config.schemas import compose_config
    from unified.loop.experiment import Experiment

    base = [f"experiment={args.preset}", f"algo.batch_size={batch_size}", "progress=none", f"threads={args.threads}"]
    if args.device:
        base.append(f"device={args.device}")
    name = compose_config(base).algo.name
    reference = REFERENCE[name]
    dirs, runs = tempfile.TemporaryDirectory(), itertools.count()

    def experiment(fast: bool, **loss_kwargs):
        cfg = compose_config([*base, f"fast={str(fast).lower()}"])
        with stock_loss_built_with(name, **loss_kwargs) if loss_kwargs else nullcontext():
            return Experiment(cfg, Path(dirs.name) / f"run{next(runs)}")

    source = experiment(True)  # the buffer (and the weights) every variant uses
    fill_buffer(source)
    replay_buffer, weights = source.replay_buffer, source.algo.state_dict()

    def sample():
        return replay_buffer.sample(batch_size)

    def agent(fast: bool, **loss_kwargs):
        algo = experiment(fast, **loss_kwargs).algo
        algo.load_state_dict(weights)
        return algo

    cuda = torch.device(args.device or compose_config(base).device).type == "cuda"
    wanted = {KEYS[key] for key in args.variants} | {FAST, STOCK}  # the two every ratio needs
    stock = agent(False)
    fast_variant = Variant(FAST, update_of(source.algo), "unified's loss and ForeachSoftUpdate", fast=True)
    stock_variant = Variant(STOCK, update_of(stock), f"TorchRL's {reference.__name__} and SoftUpdate", fast=False)
    variants = [fast_variant, stock_variant]
    if NO_VMAP not in wanted:
        variants.append(Variant(NO_VMAP, note="skipped: not in --variants"))
    elif takes_deactivate_vmap(reference):
        algo = agent(False, deactivate_vmap=True)
        assert algo.loss.deactivate_vmap
        variants.append(Variant(NO_VMAP, update_of(algo), f"{reference.__name__}(deactivate_vmap=True)", fast=False))
    else:
        variants.append(
            Variant(NO_VMAP, note=f"n/a: TorchRL 0.14.1's {reference.__name__} has no deactivate_vmap (no vmap)")
        )
    later = []  # (variant, how to compile it): each timed in its own phase
    for label, fast in ((STOCK_COMPILED, False), (FAST_COMPILED, True)):
        variant = Variant(label, fast=fast)
        if label not in wanted:
            variant.note = "skipped: not in --variants"
        elif not args.compile:
            variant.note = "skipped: --quick or --no-compile (the compilation takes 5-40 s per variant here)"
        else:
            later.append(
                (
                    variant,
                    functools.partial(compiled, variant, agent(fast), sample, args.compile_mode or "reduce-overhead"),
                )
            )
        variants.append(variant)
    variant = Variant(CUDAGRAPHS, fast=False)
    if CUDAGRAPHS not in wanted:
        variant.note = "skipped: not in --variants"
    elif not torch.cuda.is_available():
        variant.note = (
            f"skipped: torch.cuda.is_available() is False (torch {torch.__version__}, no GPU on this machine)"
        )
    elif not cuda:
        variant.note = "skipped: the agent is on the CPU; pass --device cuda"
    elif not args.compile:
        variant.note = "skipped: --quick or --no-compile"
    else:
        later.append((variant, functools.partial(compiled, variant, agent(False), sample, "default", cudagraphs=True)))
    variants.append(variant)

    def phase(members: list[Variant]) -> dict[str, float]:
        """Times the members interleaved; sets each one's `ms` and ratios; returns the medians by name."""
        for variant in members:  # warm-up
            time_slice(variant.step, sample, args.warmup)
        _, graphs = compile_counters()
        times = interleaved(lambda variant: time_slice(variant.step, sample, args.updates), members, args.repeats)
        slices = {variant.name: slices for variant, slices in zip(members, times)}
        recompiled = compile_counters()[1] - graphs
        for variant in members:
            variant.ms = statistics.median(slices[variant.name])
            variant.vs_stock, variant.vs_fast = (
                ratio(slices[variant.name], slices[STOCK]),
                ratio(slices[variant.name], slices[FAST]),
            )
            if variant.compile_s is not None and recompiled:  # its steady state included compilation
                variant.note += f"; WARNING: {recompiled} graph(s) compiled during the timed slices"
        return {name: statistics.median(times) for name, times in slices.items()}

    try:
        eager = [v for v in variants if v.step is not None]
        phase(eager)
        eager_ms = (fast_variant.ms, fast_variant.vs_stock, stock_variant.ms, stock_variant.vs_fast)
        for variant, compile_it in later:
            torch._dynamo.reset()  # the previous compiled variant's caches and guards go
            compile_it()
            if variant.step is None:  # the compilation failed: its note says how
                continue
            medians = phase([fast_variant, stock_variant, variant])
            variant.note += f"; its phase: fast=true {medians[FAST]:.2f}, fast=false {medians[STOCK]:.2f} ms"
            variant.step = None  # its compiled code goes with the next reset
        fast_variant.ms, fast_variant.vs_stock, stock_variant.ms, stock_variant.vs_fast = (
            eager_ms  # their rows: the eager phase's
        )
        fast_variant.vs_fast = stock_variant.vs_stock = 1.0
        soft = bench_soft_update(stock.loss, stock.cfg.tau, args.repeats, args.updates * 5)
    finally:
        dirs.cleanup()
    return variants, soft


def bench_soft_update(loss, tau: float, repeats: int, calls: int) -> tuple[float, float, float, int]:
    """ms per step() of ForeachSoftUpdate and of TorchRL's SoftUpdate over the same loss's parameters
    (interleaved, medians)."""
    from torchrl.objectives import SoftUpdate

    from unified.fast import accelerate_modules

    ours, theirs = SoftUpdate(loss, tau=tau), SoftUpdate(loss, tau=tau)
    accelerate_modules(ours)
    (a, b), (sa, sb) = interleaved_medians([ours.step, theirs.step], repeats, calls)
    return a, b, ratio(sa, sb), len(ours._source_data)


def print_update_table(preset: str, batch_size: int, variants: list[Variant], repeats: int, updates: int) -> None:
    print(f"\n### {preset}, batch {batch_size}: ms per update, median of {repeats} slices of {updates} updates\n")
    print(
        "| variant | ms/update | vs fast=false | vs fast=true | first call (compile) s | how |\n"
        "|---|---|---|---|---|---|"
    )
    for v in variants:
        if v.ms is not None:
            compile_s = "-" if v.compile_s is None else f"{v.compile_s:.1f}"
            print(
                f"| {v.name} | {v.ms:.2f} | {v.vs_stock:.2f}x | {v.vs_fast:.2f}x | {compile_s} | {v.note} |", flush=True
            )
        else:
            print(f"| {v.name} | - | - | - | - | {v.note} |", flush=True)


def print_soft_update_table(preset: str, soft: tuple[float, float, float, int], repeats: int, calls: int) -> None:
    a, b, r, pairs = soft
    print(f"\n### {preset}: the soft target update alone, ms per step(), median of {repeats} slices of {calls} steps\n")
    print(
        "| parameter pairs | fast=true: ForeachSoftUpdate (ms) | fast=false: SoftUpdate (ms) "
        "| fast=true / fast=false |\n"
        "|---|---|---|---|\n"
        f"| {pairs} | {a:.3f} | {b:.3f} | {r:.2f}x |",
        flush=True,
    )


def interleaved_medians(calls_of: list, repeats: int, calls: int) -> tuple[list[float], list[list[float]]]:
    """ms per call of each function: the median of `repeats` slices of `calls` calls, interleaved; and the slices."""

    def slice_of(fn):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        return (time.perf_counter() - start) / calls * 1e3

    slices = interleaved(slice_of, calls_of, repeats)
    return [statistics.median(times) for times in slices], slices


def bench_encoder(repeats: int, calls: int = 50) -> None:
    from unified.config.schemas import compose_config
    from unified.fast.acting import FramePool
    from unified.networks import build_network
    from unified.networks.cnn import ConvEncoder

    cfg = compose_config(["experiment=thesis_catch_dqn_tuned"]).network
    from unified.fast import accelerate_modules

    ours = build_network(cfg, (1, 80, 80), 3, "action_value").module
    accelerate_modules(ours)
    theirs = build_network(cfg, (1, 80, 80), 3, "action_value").module  # nn.AvgPool2d on frames scaled to [0, 1]
    theirs.load_state_dict(ours.state_dict())
    assert isinstance(ours[0], ConvEncoder) and isinstance(ours[0].convs[0], FramePool)
    assert isinstance(theirs[0].convs[0], torch.nn.AvgPool2d)
    frames = torch.randint(0, 256, (128, 1, 80, 80), dtype=torch.uint8)
    with torch.no_grad():
        torch.testing.assert_close(ours(frames), theirs(frames))
        (a, b), (sa, sb) = interleaved_medians([lambda: ours(frames), lambda: theirs(frames)], repeats, calls)
    print(f"\n### Catch CNN forward, 128 uint8 frames: ms per call, median of {repeats} slices of {calls} calls\n")
    print(
        "| network | fast=true: FramePool (ms) | fast=false: nn.AvgPool2d (ms) | fast=true / fast=false |\n"
        "|---|---|---|---|\n"
        f"| nips convs, downsample 2 | {a:.2f} | {b:.2f} | {ratio(sa, sb):.2f}x |",
        flush=True,
    )


def bench_lstm_step(repeats: int, calls: int = 500, envs: int = 4) -> None:
    from tensordict import TensorDict
    from torchrl.data import Categorical
    from torchrl.modules import LSTMModule

    from unified.algorithms import ALGORITHMS
    from unified.config.schemas import compose_config
    from unified.fast.acting import StepLSTMModule

    cfg = compose_config(["experiment=thesis_catch_reinforce_lstm_tuned"])
    algo_cls, cpu = ALGORITHMS["reinforce"].target, torch.device("cpu")
    from unified.fast import accelerate

    fast = algo_cls(cfg.algo, cfg.network, (1, 80, 80), Categorical(3), cpu)  # Catch: 3 actions
    accelerate(fast)
    ours = fast.collect_policy
    theirs = algo_cls(cfg.algo, cfg.network, (1, 80, 80), Categorical(3), cpu).collect_policy
    theirs.load_state_dict(ours.state_dict())
    lstm = next(m for m in ours.modules() if isinstance(m, StepLSTMModule))
    assert not any(isinstance(m, StepLSTMModule) for m in theirs.modules()) and any(
        isinstance(m, LSTMModule) for m in theirs.modules()
    )
    size, layers = cfg.network.hidden_size, cfg.network.num_layers
    td = TensorDict(
        {
            "observation": torch.randint(0, 256, (envs, 1, 80, 80), dtype=torch.uint8),
            "is_init": torch.arange(envs).unsqueeze(-1) % 3 == 0,
        },
        batch_size=[envs],
    )
    for key in lstm.in_keys[1:3]:  # the recurrent states the collector stored
        td.set(key, torch.randn(envs, layers, size))
    with torch.no_grad():
        torch.testing.assert_close(ours(td.clone())["logits"], theirs(td.clone())["logits"])
        (a, b), (sa, sb) = interleaved_medians([lambda: ours(td.clone()), lambda: theirs(td.clone())], repeats, calls)
    print(
        f"\n### Catch REINFORCE+LSTM policy, one collection step of {envs} envs: ms per step, "
        f"median of {repeats} slices of {calls} steps\n"
    )
    print(
        "| network | fast=true: StepLSTMModule (ms) | fast=false: LSTMModule (ms) | fast=true / fast=false |\n"
        "|---|---|---|---|\n"
        f"| {cfg.network.encoder} convs, LSTM {size} | {a:.3f} | {b:.3f} | {ratio(sa, sb):.2f}x |",
        flush=True,
    )


def bench_collection(repeats: int, batches: int = 5, preset: str = "cartpole_ppo") -> None:
    """Collector frames/s of a preset with its fast=true policy (CategoricalSampler) and its fast=false one."""
    from unified.config.schemas import compose_config
    from unified.loop.experiment import Experiment

    with tempfile.TemporaryDirectory() as tmp:
        collectors = {}
        for fast in (True, False):
            cfg = compose_config([f"experiment={preset}", "progress=none", f"fast={str(fast).lower()}"])
            collector = Experiment(cfg, Path(tmp) / f"fast_{fast}").make_collector()
            collectors[fast] = (collector, iter(collector))
            next(collectors[fast][1])  # warm-up (and the first reset)

        def rate_of(fast) -> float:
            batches_of = collectors[fast][1]
            start, frames = time.perf_counter(), 0
            for _ in range(batches):
                frames += next(batches_of).numel()
            return frames / (time.perf_counter() - start)

        try:
            rates = dict(zip((True, False), interleaved(rate_of, [True, False], repeats)))
        finally:
            for collector, _ in collectors.values():
                collector.shutdown()
    print(
        f"\n### {preset} collection (Experiment.make_collector(), {cfg.env.num_envs} envs): frames/s, "
        f"median of {repeats} slices of {batches} batches\n"
    )
    print("| policy | frames/s | vs fast=false |\n|---|---|---|")
    for fast in (True, False):
        policy = "fast=true: CategoricalSampler" if fast else "fast=false: ProbabilisticActor"
        print(
            f"| {policy} | {statistics.median(rates[fast]):,.0f} | {ratio(rates[fast], rates[False]):.2f}x |",
            flush=True,
        )


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--preset", default="thesis_halfcheetah_ddpg_tuned", help="a DDPG, TD3 or SAC experiment preset"
    )
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[100, 256])
    parser.add_argument("--updates", type=int, default=50, help="updates per timed slice")
    parser.add_argument("--repeats", type=int, default=9, help="timed slices per variant (rounds)")
    parser.add_argument("--warmup", type=int, default=10, help="updates per variant before timing")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (training uses 1)")
    parser.add_argument(
        "--device", default=None, help="the agent's device (default: the preset's); cuda enables the CUDA graphs row"
    )
    parser.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the torch.compile rows (default: on, off with --quick)",
    )
    parser.add_argument(
        "--compile-mode",
        default=None,
        help="torch.compile mode (default reduce-overhead, as TorchRL's sota without CUDA graphs; "
        "on a CPU it compiles as default)",
    )
    parser.add_argument(
        "--variants",
        nargs="+",
        choices=list(KEYS),
        default=list(KEYS),
        help="the update variants to time (fast and stock always: the ratios' baselines)",
    )
    parser.add_argument(
        "--quick", action="store_true", help="a smoke run: 2 repeats of 3 updates, the first batch size, no compile"
    )
    parser.add_argument(
        "--sections",
        nargs="+",
        choices=["updates", "encoder", "lstm", "collection"],
        default=["updates", "encoder", "lstm", "collection"],
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.updates, args.repeats, args.warmup, args.batch_sizes = 3, 2, 1, args.batch_sizes[:1]
    if args.compile is None:
        args.compile = not args.quick
    torch.set_num_threads(args.threads)

    from unified.config.schemas import compose_config

    name = compose_config([f"experiment={args.preset}"]).algo.name
    if name not in REFERENCE:
        raise SystemExit(
            f"bench_updates.py: error: --preset {args.preset} trains {name}, not ddpg, td3 or sac; "
            "pick a *_ddpg, *_td3 or *_sac preset"
        )
    print(
        f"# bench_updates.py {' '.join(argv if argv is not None else sys.argv[1:])}\n\n"
        f"torch {torch.__version__}, torchrl {__import__('torchrl').__version__}, "
        f"tensordict {__import__('tensordict').__version__}, {torch.get_num_threads()} torch thread(s), "
        f"CUDA {'available' if torch.cuda.is_available() else 'not available'}",
        flush=True,
    )
    if "updates" in args.sections:
        for batch_size in args.batch_sizes:
            variants, soft = bench_updates(args, batch_size)
            print_update_table(args.preset, batch_size, variants, args.repeats, args.updates)
        print_soft_update_table(
            args.preset, soft, args.repeats, args.updates * 5
        )  # the last batch size's agent: no batch in it
    if "encoder" in args.sections:
        bench_encoder(args.repeats, 5 if args.quick else 50)
    if "lstm" in args.sections:
        bench_lstm_step(args.repeats, 20 if args.quick else 500)
    if "collection" in args.sections:
        bench_collection(args.repeats, 1 if args.quick else 5)


if __name__ == "__main__":
    main()
