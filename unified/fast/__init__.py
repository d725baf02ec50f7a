"""The hand-written fast paths, in one room.

The rest of unified builds TorchRL's (and torch's) stock modules only. With `fast=true` (the default) the experiment
calls, once its algorithm is built:
  - `enable(True)`: whether the fast paths may run here (the versions of unified.fast.internals.TESTED; otherwise one
    warning line and the stock path), and the start-up shortcut over tensordict's `from_any` (shortcuts.py);
  - `accelerate(algo)`: swaps each stock module the algorithm built for its stand-in, after the build;
  - `make_collector(...)`: the lean collector (collector.py) where it knows the env, else TorchRL's `Collector`.
`fast=false` calls none of them: pure TorchRL.

Each stand-in computes what the module it replaces computes, from the same parameters and the same random draws
(tests/fast/ compares every pair):
  - losses.py: `FastDQNLoss`, `FastDDPGLoss`, `FastTD3Loss`, `FastSACLoss` (forward on plain tensors), and
    `ForeachSoftUpdate` (one fused lerp); ppo_loss.py: `FastClipPPOLoss`. Each is a subclass of the stock class,
    adopted in place (`adopt`: the object's class changes, its parameters, optimisers and state_dict stay);
  - acting.py: the collection policy (`CategoricalSampler`, `TanhNormalSampler`, `EGreedyQPolicy`,
    `GaussianNoisePolicy`), the LSTM's one
    step (`StepLSTMModule`), DDPG's OU noise step (`OUNoiseStep`) and frame pooling (`PooledConvEncoder`);
  - collector.py: `LeanCollector`, a TorchRL collector that steps the envs it knows without the generic checks.
Every library internal they read is listed in internals.py, with the versions it was tested on.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Callable, Optional

from unified.fast.internals import fast_paths_supported
from unified.fast.shortcuts import return_tensors_at_once, skip_hydra_mode_composition

__all__ = ["enable", "accelerate", "accelerate_modules", "make_collector", "skip_hydra_mode_composition"]


def enable(requested: bool) -> bool:
    """Whether this run takes the fast paths: asked for (`fast`) and supported by the installed versions. When it
    does, the start-up shortcut is put in place before any env or collector is built."""
    if not requested or not fast_paths_supported():
        return False
    return_tensors_at_once()
    return True


def _reachable_modules(roots) -> list:
    """Every nn.Module under `roots`, also those a TorchRL loss keeps outside its module tree (in its __dict__)."""
    from torch import nn

    seen, order, todo = set(), [], [r for r in roots if isinstance(r, nn.Module)]
    while todo:
        module = todo.pop()
        if id(module) in seen:
            continue
        seen.add(id(module))
        order.append(module)
        todo.extend(module.children())
        todo.extend(v for v in vars(module).values() if isinstance(v, nn.Module))
    return order


def _stand_ins() -> dict[type, type]:
    """stock class -> its stand-in, for the modules swapped in place (an exact class match only: a subclass of a
    stock class may compute something else)."""
    from torchrl.modules import LSTMModule
    from torchrl.objectives import ClipPPOLoss, DDPGLoss, DQNLoss, SACLoss, SoftUpdate, TD3Loss

    from unified.algorithms.ddpg import EpisodicOUNoise
    from unified.fast.acting import OUNoiseStep, PooledConvEncoder, StepLSTMModule
    from unified.fast.losses import FastDDPGLoss, FastDQNLoss, FastSACLoss, FastTD3Loss, ForeachSoftUpdate
    from unified.fast.ppo_loss import FastClipPPOLoss
    from unified.networks.cnn import ConvEncoder

    table = {
        DQNLoss: FastDQNLoss,
        DDPGLoss: FastDDPGLoss,
        TD3Loss: FastTD3Loss,
        SACLoss: FastSACLoss,
        SoftUpdate: ForeachSoftUpdate,
        ConvEncoder: PooledConvEncoder,
        LSTMModule: StepLSTMModule,
        EpisodicOUNoise: OUNoiseStep,
    }
    table[ClipPPOLoss] = FastClipPPOLoss
    return table


def _adopt_in_place(objects, table: dict[type, type], applied: list[str]) -> None:
    for obj in objects:
        stand_in = table.get(type(obj))
        if stand_in is not None and getattr(stand_in, "takes", lambda o: True)(obj):
            stand_in.adopt(obj)
            if hasattr(obj, "diagnostics"):  # FastClipPPOLoss: unified's PPO and GAIL read only the three loss terms
                obj.diagnostics = False
            applied.append(stand_in.__name__)


def _collection_policy(policy) -> tuple[object, str]:
    """The stand-in for the module that acts, or `policy` itself (and "" when there is none)."""
    from tensordict.nn import TensorDictSequential
    from torchrl.modules import EGreedyModule, LSTMModule, QValueActor

    from unified.fast.acting import EGreedyQPolicy, GaussianNoisePolicy, TanhNormalSampler, categorical_policy
    from unified.networks.heads import Actor

    if isinstance(policy, Actor):
        if any(isinstance(m, LSTMModule) for m in policy.modules()):  # a recurrent actor steps through StepLSTMModule
            return policy, ""
        if policy.discrete:
            return categorical_policy(policy), "CategoricalSampler"
        if TanhNormalSampler.takes(policy):
            space = policy.spec["action"].space if "action" in policy.spec.keys() else policy.spec.space
            return TanhNormalSampler(policy, space.low, space.high), "TanhNormalSampler"
        return policy, ""
    if (
        type(policy) is TensorDictSequential
        and len(policy.module) == 2
        and isinstance(policy.module[0], QValueActor)
        and type(policy.module[1]) is EGreedyModule
        and policy.module[1].action_key == "action"
    ):
        return EGreedyQPolicy(policy.module[0], policy.module[1]), "EGreedyQPolicy"
    if GaussianNoisePolicy.takes(policy):
        return GaussianNoisePolicy(*policy.module), "GaussianNoisePolicy"
    return policy, ""


def accelerate_modules(*roots) -> list[str]:
    """Swaps the stand-ins into every module under `roots` (and into the roots that are no modules, such as a
    SoftUpdate); returns the names of those it swapped in."""
    from torch import nn

    applied: list[str] = []
    modules = _reachable_modules(roots)
    _adopt_in_place(modules, _stand_ins(), applied)
    _adopt_in_place([r for r in roots if not isinstance(r, nn.Module)], _stand_ins(), applied)
    return applied


def accelerate(algo) -> list[str]:
    """Swaps the stand-ins into an algorithm built of stock modules, its collection policy included; returns the
    names of those it swapped in: none for dict observations, since the stand-ins read one "observation" tensor."""
    if isinstance(algo.observation_shape, Mapping):
        return []
    applied = accelerate_modules(*algo.modules().values(), algo.collect_policy, *vars(algo).values())
    algo.collect_policy, name = _collection_policy(algo.collect_policy)
    if name:
        applied.append(name)
    return applied


def make_collector(env, policy, *, lean: bool = True, random_phase_limit: Optional[Callable[[], int]] = None, **kwargs):
    """The lean collector where `lean` (fast=true) and it knows `env` and `policy` (its random phase in large batches,
    each ending at or before `random_phase_limit()` frames from now), else TorchRL's `Collector`; the same other
    arguments either way."""
    from torchrl.collectors import Collector

    from unified.fast.collector import RANDOM_PHASE_FRAMES, LeanCollector

    if lean and LeanCollector.takes(env, policy):
        return LeanCollector(
            env, policy, random_phase_frames=RANDOM_PHASE_FRAMES, random_phase_limit=random_phase_limit, **kwargs
        )
    return Collector(env, policy, **kwargs)
