"""LeanCollector: TorchRL's single-process `Collector`, batch for batch, for the envs unified knows.

TorchRL's per-step path (`EnvBase.step_and_maybe_reset`: shape and spec checks, done completion,
`step_mdp`, `maybe_reset`, then the collector's own bookkeeping and a TensorDict stack per batch)
costs the same whatever the number of envs, and at one or a few envs it is most of a step's
time. For the envs listed in `LeanCollector.takes` (unified's native envs and the gym adapter's
`VectorGymEnv`, bare or under the transforms unified adds) this collector calls the env's own
`_step`, and `_reset` for the envs that ended, and builds the batch with one `torch.stack` per key.

What stays TorchRL's Collector's: the iterator (`for batch in collector`), the batch ([num_envs, T],
the same keys, dtypes, devices and dim names, private "_" keys left out), `init_random_frames`
(whole batches of `full_action_spec.rand()`, the same random stream, so the same seed gives the
same batches), the policy call made at construction to learn its output keys (it draws random
numbers too), `_carrier` (the open rollout that unified.checkpoint saves and restores), `set_seed`,
`state_dict`, `shutdown`. tests/fast/test_collector.py checks the batches against Collector's.

One thing Collector cannot do: the random phase in large batches (`random_phase_frames`), see
`LeanCollector._batch_steps`.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable, Iterator, Optional

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.collectors import BaseCollector
from torchrl.envs import Compose, EnvBase, Transform, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import set_exploration_modules_spec_from_env

# the private attributes of torchrl and tensordict this module relies on are listed in unified.fast.internals

RANDOM_PHASE_FRAMES = 1000  # the random phase in batches of up to this many frames (at least one normal batch)

# what a step leaves out of the batch: TorchRL's Collector drops private keys (`_postproc`)
_PRIVATE = "_"


def _is_private(key) -> bool:
    return any(part.startswith(_PRIVATE) for part in ((key,) if isinstance(key, str) else key))


def _known_envs() -> tuple[type, ...]:
    """The env classes whose `_step` / `_reset` this collector calls: their outputs are complete (every done
    key, the specs' shapes), so EnvBase.step's completion and checks have nothing to do."""
    from unified.envs.ballbalance import BallBalanceEnv
    from unified.envs.cartpole import CartPoleEnv
    from unified.envs.catch import CatchEnv
    from unified.envs.dmc import DMControlBatch
    from unified.envs.driving import DrivingEnv
    from unified.envs.gym import VectorGymEnv
    from unified.envs.robotics import GoalVectorEnv

    return CartPoleEnv, CatchEnv, BallBalanceEnv, DrivingEnv, DMControlBatch, VectorGymEnv, GoalVectorEnv


def _known_transforms() -> tuple[type, ...]:
    """The transforms unified puts on those envs (policy transforms, frame stacking, pixels)."""
    from torchrl.envs import CatFrames, GrayScale, InitTracker, TensorDictPrimer, ToTensorImage

    from unified.envs.gym import ResizeImage

    return InitTracker, TensorDictPrimer, CatFrames, ToTensorImage, GrayScale, ResizeImage


def _levels(env: EnvBase) -> tuple[list, EnvBase]:
    """Every transform of every TransformedEnv level (Compose unpacked), and the env inside them all."""
    transforms = []
    while isinstance(env, TransformedEnv):
        pending = [env.transform]
        while pending:
            t = pending.pop(0)
            if type(t) is Compose:
                pending[:0] = list(t.transforms)
            else:
                transforms.append(t)
        env = env.base_env
    return transforms, env


def _flat_tree(tree: dict) -> Optional[list[str]]:
    """The keys of a _StepMDP key tree that has no nested level; None if it has one."""
    return None if any(sub is not None for sub in tree.values()) else list(tree)


def _as_tuple(key) -> tuple:
    return (key,) if isinstance(key, str) else tuple(key)


def _entries(td: TensorDictBase) -> dict:
    """A TensorDict's first-level entries as its own dict (no copy, no per-key lookup); a copy for other kinds."""
    return td._tensordict if type(td) is TensorDict else dict(td.items())


class _Record:
    """A batch's entries step by step: flat root keys, flat "next" keys, nested keys (looked up the slow way), and
    the batch keys no step provides (zeros: a policy's outputs in the random phase)."""

    def __init__(self, layout: tuple[list, list]):
        recorded, zeros = layout
        self.root = [(key, []) for key, where in recorded if where == "root" and isinstance(key, str)]
        self.next = [(key, []) for key, where in recorded if where == "next" and isinstance(key, str)]
        self.nested = [(key, where, []) for key, where in recorded if not isinstance(key, str)]
        self.zeros = zeros  # [(key, where, template entry [num_envs, ...])]


def _uniform(spec) -> Optional[Callable[[], torch.Tensor]]:
    """Bounded.rand of a finite float box, written out: the same draw (uniform_ over the spec's shape), the same
    arithmetic (low + u * (high - low), clamped into the box), so the same numbers; TorchRL's generic rand costs
    about as much as a MuJoCo step. None for any other spec (its own rand() is then called)."""
    from torchrl.data import Bounded

    floats = (torch.float, torch.double, torch.half)
    if not isinstance(spec, Bounded) or type(spec).rand is not Bounded.rand or spec.dtype not in floats:
        return None
    if min(spec.shape, default=0) < 0:  # a heterogeneous shape
        return None
    low, high = spec.space.low, spec.space.high
    if low.dtype != spec.dtype or high.dtype != spec.dtype or not (low.isfinite().all() and high.isfinite().all()):
        return None
    span, shape, dtype, device = high - low, tuple(spec.shape), spec.dtype, spec.device

    def draw() -> torch.Tensor:
        out = torch.zeros(shape, dtype=dtype, device=device).uniform_() * span + low
        return torch.maximum(torch.minimum(out, high), low)

    return draw


def _integers(spec) -> Optional[Callable[[], torch.Tensor]]:
    """Categorical.rand without a mask, written out: its one torch.randint call, so the same numbers, without the
    spec's per-call shape handling. None for any other spec."""
    from torchrl.data import Categorical

    if not isinstance(spec, Categorical) or type(spec).rand is not Categorical.rand or spec.mask is not None:
        return None
    if spec._undefined_n or min(spec.shape, default=0) < 0:
        return None
    n, shape, dtype, device = spec.space.n, torch.Size(spec.shape), spec.dtype, spec.device
    return lambda: torch.randint(0, n, shape, device=device, dtype=dtype)


class LeanCollector(BaseCollector):
    """A single-process collector with TorchRL `Collector`'s batches; `takes(env)` says for which envs.

    Arguments as Collector's (the subset unified uses). `random_phase_frames` > 0: batches that start
    in the random phase may hold up to that many frames (whole multiples of `frames_per_batch`),
    and `random_phase_limit()`, when given, caps each one (the frames until the consumer needs a
    batch boundary); 0 (the default): every batch has `frames_per_batch` frames, as Collector's."""

    def __init__(
        self,
        create_env_fn: EnvBase,
        policy: Callable[[TensorDictBase], TensorDictBase],
        *,
        frames_per_batch: int,
        total_frames: int = -1,
        init_random_frames: Optional[int] = None,
        device=None,
        exploration_type: ExplorationType = ExplorationType.RANDOM,  # Collector's default
        auto_register_policy_transforms: Optional[bool] = False,
        trust_policy: Optional[bool] = True,
        track_traj_ids: bool = False,
        random_phase_frames: int = 0,
        random_phase_limit: Optional[Callable[[], int]] = None,
    ):
        super().__init__()
        env = create_env_fn
        if not self.takes(env, policy):
            raise TypeError(f"LeanCollector does not take this env/policy ({env!r}); use torchrl's Collector")
        if track_traj_ids or auto_register_policy_transforms:
            raise TypeError("LeanCollector keeps no trajectory ids and adds no policy transforms (add them to the env)")
        device = env.device if device is None else torch.device(device)
        if device != env.device:
            raise TypeError(f"LeanCollector collects on the env's device ({env.device}), not {device}")
        self.closed = False
        self.env, self.policy, self.device = env, policy, device
        self.storing_device = self.policy_device = self.env_device = device
        self.exploration_type = exploration_type
        self.trust_policy = True
        self.n_env = env.batch_size.numel()
        self.frames_per_batch = -(-frames_per_batch // self.n_env)  # steps per env, rounded up as Collector does
        self.requested_frames_per_batch = self.frames_per_batch * self.n_env
        self.total_frames = float("inf") if total_frames is None or total_frames < 0 else int(total_frames)
        self.init_random_frames = int(init_random_frames) if init_random_frames not in (None, -1) else 0
        self.random_phase_frames, self.random_phase_limit = int(random_phase_frames), random_phase_limit
        self._frames, self._iter = 0, -1
        self._iterator = None

        if isinstance(policy, nn.Module):
            set_exploration_modules_spec_from_env(policy, env)  # as Collector: modules without a spec get the env's
        # EnvBase.rand_action's draws: the full action spec's rand(), key by key
        actions = env.full_action_spec.items(True, True)
        self._random_actions = [(key, _uniform(spec) or _integers(spec) or spec.rand) for key, spec in actions]
        self._layouts: dict[bool, list] = {}  # random / policy batches -> where each batch key comes from
        step_mdp = env._step_mdp
        self._not_carried = set(step_mdp.exclude_from_root)  # root entries a step drops (next, done, reward, _reset)
        self._from_next = _flat_tree(step_mdp.keys_from_next)  # what it takes from "next" (observations, done flags)
        self._env_step, self._env_reset = env._step, env._reset  # a TransformedEnv's run its transforms

        with torch.no_grad():
            self._carrier = env.reset()
            self._template, self._policy_keys = self._probe_policy()

    # ------------------------------------------------------------------ which envs
    @classmethod
    def takes(cls, env, policy=None) -> bool:
        """Whether this collector gives exactly Collector's batches for `env` (and `policy`, whose
        parameters must be on the env's device, without a full spec): one of unified's native envs or
        VectorGymEnv, with a 1-d batch, the plain done/reward/action keys, under unified's own transforms."""
        if not isinstance(env, EnvBase):
            return False
        transforms, base = _levels(env)
        if type(base) not in _known_envs() or any(type(t) not in _known_transforms() for t in transforms):
            return False
        if any(type(t)._post_step_mdp_hooks is not Transform._post_step_mdp_hooks for t in transforms):
            return False
        if len(env.batch_size) != 1 or not env.batch_locked:
            return False
        if (
            list(env.done_keys) != ["done", "terminated", "truncated"]
            or list(env.reset_keys) != ["_reset"]
            or list(env.reward_keys) != ["reward"]
            or list(env.action_keys) != ["action"]
        ):
            return False
        for level in (env, base):
            if (
                level._supports_set_state
                or level.__dict__.get("_torchrl_native_autoreset", False)
                or "_compiled_step_and_maybe_reset" in level.__dict__
            ):
                return False
        step_mdp = env._step_mdp
        if _flat_tree(step_mdp.exclude_from_root) is None or _flat_tree(step_mdp.keys_from_next) is None:
            return False
        if isinstance(policy, nn.Module):
            if any(p.device != env.device for p in (*policy.parameters(), *policy.buffers())):
                return False  # Collector would copy such a policy to the env's device
        spec = getattr(policy, "spec", None)
        if spec is not None and all(v is not None for v in spec.values(True, True)):
            return False  # Collector reads such a policy's output keys from its spec (no unified policy has one)
        return True

    # ------------------------------------------------------------------ construction: Collector's policy probe
    def _probe_policy(self) -> tuple[TensorDictBase, list]:
        """A zero [num_envs] TensorDict with every key a batch holds, and the policy's output keys, found as
        Collector._maybe_make_final_rollout finds them for a policy without a full spec (`takes` refuses one
        with it): by calling the policy once on a copy of the carrier, which draws random numbers as Collector's
        call does, and keeping the entries it added or changed."""
        policy, carrier = self.policy, self._carrier
        template = self.env.fake_tensordict().to(self.storing_device)
        template.update(carrier.copy())
        policy_input = carrier.copy()
        input_copy, input_clone = policy_input.copy(), policy_input.clone()
        output = policy(policy_input)

        def changed(name, value_output, value_input, value_input_clone):  # Collector's filter_policy, the same test
            if value_input is None or (
                value_output is not value_input
                and (
                    value_output.device != value_input_clone.device
                    or ~torch.isclose(value_output, value_input_clone).any()
                )
            ):
                return value_output

        changed_keys = output.apply(changed, input_copy, input_clone, default=None, filter_empty=True, named=True)
        keys = list(changed_keys.keys(True, True))
        template.update(output.select(*keys))
        return template.clone().zero_(), keys  # a clone: the template holds the carrier's tensors

    # ------------------------------------------------------------------ collection
    def iterator(self) -> Iterator[TensorDictBase]:
        while self._frames < self.total_frames:
            self._iter += 1
            batch = self.rollout(self._batch_steps())
            self._frames += batch.numel()
            if self._frames >= self.total_frames:
                self.env.close()
            yield batch

    def _batch_steps(self) -> int:
        """Steps per env in the next batch. Hand-written (Collector's batches all have one size): a batch that
        starts in the random phase spans up to `random_phase_frames` (several batches' worth, never past
        `random_phase_limit()`), but the last random batch has the normal size, so that the first batch any
        learner learns from looks as it would have; random frames are drawn step by step either way, so
        the actions and transitions are those of the batches it stands for."""
        steps, frames = self.frames_per_batch, self.requested_frames_per_batch
        if not self.random_phase_frames or self._frames >= self.init_random_frames:
            return steps
        random_batches_left = -(-(self.init_random_frames - self._frames) // frames)
        batches = min(max(1, self.random_phase_frames // frames), random_batches_left - 1)
        if self.random_phase_limit is not None:
            batches = min(batches, -(-self.random_phase_limit() // frames))
        return steps * max(1, batches)

    @torch.no_grad()
    def rollout(self, steps: Optional[int] = None) -> TensorDictBase:
        """One batch [num_envs, steps] (default: frames_per_batch / num_envs), as Collector.rollout collects it: per
        step the policy's action (or a random one), the env's step, the step's entries kept for the batch, then
        the next step's carrier (`_next_carrier`)."""
        steps = self.frames_per_batch if steps is None else steps
        random = self._frames < self.init_random_frames
        carrier, record = self._carrier, None
        with set_exploration_type(self.exploration_type):
            for _ in range(steps):
                if random:
                    for key, draw in self._random_actions:
                        carrier._set_str(key, draw(), inplace=False, validated=True)
                else:
                    output = self.policy(carrier)
                    if output is not carrier:
                        carrier.update(output, keys_to_update=self._policy_keys)
                preset = _entries(carrier).get("next")  # a policy may write next entries (an LSTM's next state)
                following = self._env_step(carrier)
                if preset is not None:
                    following.update(preset.exclude(*following.keys(True, True)))
                if record is None:
                    record = self._record_layout(random, carrier, following)
                root, after = _entries(carrier), _entries(following)
                for key, values in record.root:
                    values.append(root[key])
                for key, values in record.next:
                    values.append(after[key])
                for key, where, values in record.nested:
                    values.append((carrier if where == "root" else following).get(key))
                carrier = self._next_carrier(root, after, carrier)
        self._carrier = carrier
        return self._batch(record, steps)

    def _next_carrier(self, root: dict, after: dict, carrier: TensorDictBase) -> TensorDictBase:
        """step_mdp then maybe_reset, hand-written for flat keys (what EnvBase.step_and_maybe_reset does, with
        TorchRL's own key lists): the root entries a step carries over, the observations and done flags of
        "next", then a partial reset of the envs that are done, merged as _update_during_reset merges it."""
        carried = {
            key: value.copy() if isinstance(value, TensorDictBase) else value
            for key, value in root.items()
            if key not in self._not_carried
        }
        for key in self._from_next:
            value = after.get(key)
            if value is not None:
                carried[key] = value
        batch_size, device = carrier.batch_size, self.env_device  # step_and_maybe_reset's input is moved there
        done = carried["done"]
        if not done.any():
            return TensorDict._new_unsafe(carried, batch_size=batch_size, device=device)
        reset = done.clone()
        fresh = self._env_reset(TensorDict._new_unsafe({"_reset": reset}, batch_size=batch_size, device=device))
        fresh_entries = {key: value for key, value in _entries(fresh).items() if key != "_reset"}
        if any(isinstance(v, TensorDictBase) for v in (*carried.values(), *fresh_entries.values())):
            out = TensorDict._new_unsafe(carried, batch_size=batch_size, device=device)  # nested: TensorDict's merge
            fresh = fresh.exclude("_reset")
            if reset.all():
                return out.update(fresh, update_batch_size=True)
            return out.where(~reset.reshape(out.shape), other=fresh, out=out, pad=0, update_batch_size=True)
        if reset.all():
            carried.update(fresh_entries)
        else:  # TensorDict.where(~reset, other=fresh, pad=0) on flat entries: an entry of one side only is 0 elsewhere
            mask = reset.reshape(batch_size)
            for key in {**carried, **fresh_entries}:
                mine, theirs = carried.get(key), fresh_entries.get(key)
                like = mine if mine is not None else theirs
                where = mask.view(*batch_size, *(1,) * (like.ndim - len(batch_size)))
                zero = torch.zeros((), dtype=like.dtype, device=like.device)
                carried[key] = torch.where(where, zero if theirs is None else theirs, zero if mine is None else mine)
        return TensorDict._new_unsafe(carried, batch_size=batch_size, device=device)

    def _record_layout(self, random: bool, carrier: TensorDictBase, following: TensorDictBase) -> _Record:
        """Where each batch key comes from (the carrier, the step's "next", or zeros), worked out at a batch's first
        step, once for random batches and once for policy batches (their entries stay the same from step to step)."""
        layout = self._layouts.get(random)
        if layout is None:
            root_keys, next_keys = set(carrier.keys(True, True)), set(following.keys(True, True))
            recorded, zeros = [], []
            for key, value in self._template.items(True, True):
                if _is_private(key):
                    continue
                if _as_tuple(key)[0] == "next":
                    inner, where, present = (key[1:] if len(key) > 2 else key[1]), "next", next_keys
                else:
                    inner, where, present = key, "root", root_keys
                if inner in present:
                    recorded.append((inner, where))
                else:
                    zeros.append((inner, where, value))
            layout = self._layouts[random] = (recorded, zeros)
        return _Record(layout)

    def _batch(self, record: _Record, steps: int) -> TensorDictBase:
        """The steps' entries stacked along time; the batch keys no step provided are zeros, as in Collector's
        preallocated rollout. Hand-written: TorchRL's TensorDict stack and clone of a batch cost more than a
        one-frame batch's step."""
        n, names, shape = self.n_env, [None, "time"], torch.Size([self.n_env, steps])
        root = {key: torch.stack(values, 1) for key, values in record.root}
        after = {key: torch.stack(values, 1) for key, values in record.next}
        nested = {
            key if where == "root" else ("next", *_as_tuple(key)): torch.stack(values, 1)
            for key, where, values in record.nested
        }
        for key, where, value in record.zeros:
            zeros = torch.zeros((n, steps, *value.shape[1:]), dtype=value.dtype, device=value.device)
            if not isinstance(key, str):
                nested[key if where == "root" else ("next", *key)] = zeros
            else:
                (root if where == "root" else after)[key] = zeros
        root["next"] = TensorDict._new_unsafe(after, batch_size=shape, device=self.storing_device, names=names)
        batch = TensorDict._new_unsafe(root, batch_size=shape, device=self.storing_device, names=names)
        for key, value in nested.items():
            batch.set(key, value)
        return batch

    # ------------------------------------------------------------------ the rest of the collector API
    def set_seed(self, seed: int, static_seed: bool = False) -> int:
        return self.env.set_seed(seed, static_seed=static_seed)

    def update_policy_weights_(self, *args, **kwargs) -> None:
        """Nothing to do: the policy is the caller's own module, not a copy."""

    def state_dict(self) -> OrderedDict:
        """Collector's: the env's transforms, the policy, the frame and batch counters."""
        env_state = self.env.transform.state_dict() if isinstance(self.env, TransformedEnv) else OrderedDict()
        state = OrderedDict(env_state_dict=env_state)
        if isinstance(self.policy, nn.Module):
            state["policy_state_dict"] = self.policy.state_dict()
        state.update({"frames": self._frames, "iter": self._iter})
        return state

    def load_state_dict(self, state_dict: OrderedDict, **kwargs) -> None:
        if isinstance(self.env, TransformedEnv) and state_dict.get("env_state_dict"):
            self.env.transform.load_state_dict(state_dict["env_state_dict"], **kwargs)
        if "policy_state_dict" in state_dict and isinstance(self.policy, nn.Module):
            self.policy.load_state_dict(state_dict["policy_state_dict"], **kwargs)
        self._frames, self._iter = state_dict["frames"], state_dict["iter"]

    def shutdown(self, timeout: Optional[float] = None, close_env: bool = True, raise_on_error: bool = True) -> None:
        """As Collector's: closes the env (unless close_env=False) and drops the open rollout."""
        if self.closed:
            return
        self.closed = True
        try:
            del self._carrier
            if close_env and not self.env.is_closed:
                self.env.close(raise_if_closed=raise_on_error)
        except Exception:
            if raise_on_error:
                raise

    def __del__(self):
        try:
            self.shutdown(raise_on_error=False)
        except Exception:
            pass

    def __repr__(self) -> str:
        return f"{type(self).__name__}({type(self.env).__name__}, frames_per_batch={self.requested_frames_per_batch})"
