"""Cost of one off-policy gradient step, our loss against TorchRL's; and of a pixel encoder's forward.

Why: on 2 CPU cores an off-policy run's speed is mostly its updates (one per frame in the DDPG
presets), and TorchRL's DDPGLoss.forward spends much of each one swapping parameter sets in and
out of the modules. This times a whole update (replay sample, loss, backward, Adam, soft target
update) of a preset's DDPG with its own loss (`FastDDPGLoss`) and with `DDPGLoss.forward` on the
same agent and buffer, the two interleaved, each the median of --repeats slices of --updates
updates; ratios are ours over TorchRL's. A SAC preset (`--preset halfcheetah_sac`) does the same
with `FastSACLoss` against `SACLoss.forward`, a TD3 one (`--preset pendulum_td3`) with `FastTD3Loss`
against `TD3Loss`'s forward, actor_loss and value_loss. Then the Catch presets' CNN (nips convs on frames pooled
2x2) on a batch of 128 uint8 frames, forward only, with our `FramePool` and with `nn.AvgPool2d`
(the same weights; interleaved, medians). Last, one collection step of the Catch REINFORCE+LSTM
preset's policy (4 envs) with our `StepLSTMModule` and with TorchRL's `LSTMModule` (same weights).

    .venv/bin/python scripts/bench_updates.py                                    # HalfCheetah preset, ~1 min
    .venv/bin/python scripts/bench_updates.py --preset thesis_ballbalance_ddpg_tuned --batch-sizes 128
    .venv/bin/python scripts/bench_updates.py --preset halfcheetah_sac --batch-sizes 256
    .venv/bin/python scripts/bench_updates.py --preset pendulum_td3 --batch-sizes 128
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch  # noqa: E402
from torchrl.objectives import DDPGLoss, SACLoss, TD3Loss  # noqa: E402

REFERENCE = {"ddpg": DDPGLoss, "sac": SACLoss, "td3": TD3Loss}  # the TorchRL loss each of ours rewrites
REFERENCE_METHODS = {DDPGLoss: ("forward",), SACLoss: ("forward",), TD3Loss: ("forward", "actor_loss", "value_loss")}


def time_updates(algo, replay_buffer, batch_size: int, updates: int, reference=None) -> float:
    """ms per update; with `reference` (a TorchRL loss class) the loss runs that class's forward and
    the methods it calls that ours replace, instead of ours."""
    names = REFERENCE_METHODS.get(reference, ()) if reference is not None else ()
    for name in names:  # instance attributes: attribute lookup finds them before the class's
        setattr(algo.loss, name, getattr(reference, name).__get__(algo.loss))
    try:
        start = time.perf_counter()
        for _ in range(updates):
            algo._gradient_step(algo.loss_terms(replay_buffer.sample(batch_size), True))
            algo.target_updater.step()
        return (time.perf_counter() - start) / updates * 1e3
    finally:
        for name in names:
            delattr(algo.loss, name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="thesis_halfcheetah_ddpg_tuned", help="a DDPG, TD3 or SAC experiment preset")
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[100, 256])
    parser.add_argument("--updates", type=int, default=100, help="updates per timed slice")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (training uses 1)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from torchrl.collectors import Collector

    from unified.config import compose_config
    from unified.experiment import Experiment

    name = compose_config([f"experiment={args.preset}"]).algo.name
    if name not in REFERENCE:
        raise SystemExit(f"bench_updates.py: error: --preset {args.preset} trains {name}, not ddpg, td3 or sac; pick a *_ddpg, *_td3 or *_sac preset")
    reference = REFERENCE[name]
    print(f"| preset | batch | ours: Fast{reference.__name__} (ms/update) | TorchRL: {reference.__name__} (ms/update) | ours / TorchRL |\n|---|---|---|---|---|")
    for batch_size in args.batch_sizes:
        cfg = compose_config([f"experiment={args.preset}", f"algo.batch_size={batch_size}", "progress=none"])
        with tempfile.TemporaryDirectory() as run_dir:
            experiment = Experiment(cfg, Path(run_dir))
            algo, replay_buffer = experiment.algo, experiment.replay_buffer
            collector = Collector(experiment.env, algo.collect_policy, frames_per_batch=256, total_frames=-1, device=algo.device)
            batches = iter(collector)
            for _ in range(8):  # 2k transitions of the untrained policy
                replay_buffer.extend(next(batches).reshape(-1))
            collector.shutdown()
            times = {"ours": [], "torchrl": []}
            for name, ref in (("ours", None), ("torchrl", reference)):
                time_updates(algo, replay_buffer, batch_size, 10, ref)  # warm-up
            for _ in range(args.repeats):
                for name, ref in (("ours", None), ("torchrl", reference)):
                    times[name].append(time_updates(algo, replay_buffer, batch_size, args.updates, ref))
            ours, theirs = statistics.median(times["ours"]), statistics.median(times["torchrl"])
            print(f"| {args.preset} | {batch_size} | {ours:.2f} | {theirs:.2f} | {ours / theirs:.2f}x |", flush=True)
    bench_encoder(args.repeats)
    bench_lstm_step(args.repeats)


def interleaved_medians(calls_of: list, repeats: int, calls: int) -> list[float]:
    """ms per call of each function: the median of `repeats` slices of `calls` calls, the functions interleaved."""
    times = [[] for _ in calls_of]
    for _ in range(repeats):
        for fn, slices in zip(calls_of, times):
            start = time.perf_counter()
            for _ in range(calls):
                fn()
            slices.append((time.perf_counter() - start) / calls * 1e3)
    return [statistics.median(slices) for slices in times]


def bench_encoder(repeats: int, calls: int = 50) -> None:
    from copy import deepcopy

    from torch import nn

    from unified.config import compose_config
    from unified.networks import build_network
    from unified.networks.cnn import ConvEncoder, FramePool

    cfg = compose_config(["experiment=thesis_catch_dqn_tuned"]).network
    ours = build_network(cfg, (1, 80, 80), 3, "action_value").module
    theirs = deepcopy(ours)
    encoder = theirs[0]
    assert isinstance(encoder, ConvEncoder) and isinstance(encoder.convs[0], FramePool)
    encoder.convs[0] = nn.AvgPool2d(encoder.convs[0].k)
    encoder.pooled = False  # AvgPool2d takes the frames scaled to [0, 1], as before FramePool
    frames = torch.randint(0, 256, (128, 1, 80, 80), dtype=torch.uint8)
    with torch.no_grad():
        torch.testing.assert_close(ours(frames), theirs(frames))
        a, b = interleaved_medians([lambda: ours(frames), lambda: theirs(frames)], repeats, calls)
    print(f"\n| Catch CNN forward, 128 frames | ours: FramePool (ms) | nn.AvgPool2d (ms) | ours / AvgPool2d |\n|---|---|---|---|\n"
          f"| nips convs, downsample 2 | {a:.2f} | {b:.2f} | {a / b:.2f}x |")


def bench_lstm_step(repeats: int, calls: int = 500, envs: int = 4) -> None:
    from copy import deepcopy

    from tensordict import TensorDict
    from torchrl.data import Categorical
    from torchrl.modules import LSTMModule

    from unified.algorithms import ALGORITHMS
    from unified.config import compose_config
    from unified.networks.lstm import StepLSTMModule

    cfg = compose_config(["experiment=thesis_catch_reinforce_lstm_tuned"])
    algo = ALGORITHMS["reinforce"].target(cfg.algo, cfg.network, (1, 80, 80), Categorical(3), torch.device("cpu"))  # Catch: 3 actions
    ours = algo.collect_policy
    theirs = deepcopy(ours)
    for module in theirs.modules():
        if isinstance(module, StepLSTMModule):
            module.__class__ = LSTMModule  # the same module and weights, TorchRL's forward
    size, layers = cfg.network.hidden_size, cfg.network.num_layers
    lstm = next(m for m in ours.modules() if isinstance(m, StepLSTMModule))
    td = TensorDict({"observation": torch.randint(0, 256, (envs, 1, 80, 80), dtype=torch.uint8),
                     "is_init": torch.arange(envs).unsqueeze(-1) % 3 == 0}, batch_size=[envs])
    for key in lstm.in_keys[1:3]:  # the recurrent states the collector stored
        td.set(key, torch.randn(envs, layers, size))
    with torch.no_grad():
        torch.testing.assert_close(ours(td.clone())["logits"], theirs(td.clone())["logits"])
        a, b = interleaved_medians([lambda: ours(td.clone()), lambda: theirs(td.clone())], repeats, calls)
    print(f"\n| Catch REINFORCE+LSTM policy step, {envs} envs | ours: StepLSTMModule (ms) | LSTMModule (ms) | ours / LSTMModule |\n"
          f"|---|---|---|---|\n| {cfg.network.encoder} convs, LSTM {size} | {a:.3f} | {b:.3f} | {a / b:.2f}x |")


if __name__ == "__main__":
    main()
