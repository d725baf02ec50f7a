"""Every non-public piece of another library that unified relies on, in one list, with the versions it was tested on.

A private attribute (a leading underscore), a private module, or a public method that unified patches. Most are the
fast paths' (unified/fast/): a stand-in that reads a stock module's internals to compute the same thing on plain
tensors. The rest are the few places where no public API does the job (checkpoints of replay buffers and of the
collector's open rollout, the gym adapter's specs). tests/test_architecture.py walks unified's source and fails on a
private attribute of another library that this list does not hold, or on an entry nothing uses any more.

Under versions of torch, torchrl or tensordict other than TESTED, `fast_paths_supported()` says no, with one warning
line, and the run takes TorchRL's stock path (fast=false) instead of failing mid-run.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from importlib import metadata
from typing import Optional

# the versions every entry below was tested on (pyproject.toml pins them)
TESTED = {
    "torch": "2.13.0",
    "torchrl": "0.14.1",
    "tensordict": "0.14.3",
    "hydra-core": "1.3.8",
    "omegaconf": "2.3.1",
    "gymnasium": "1.4.0",
    "optuna": "2.10.1",
    "dm-control": "1.0.44",
}
# the libraries whose internals the fast paths read: another version of any turns the fast paths off
FAST_PATH_LIBRARIES = ("torch", "torchrl", "tensordict")


@dataclass(frozen=True)
class Internal:
    library: str  # the distribution that owns it (a key of TESTED)
    name: str  # the private attribute or module as unified's code spells it (or a patched method)
    owner: str  # where it lives in that library
    used_in: tuple[str, ...]  # unified's files that use it
    why: str  # what no public API gives


INTERNALS: tuple[Internal, ...] = (
    # ---- the fast paths (unified/fast/)
    Internal(
        "torchrl",
        "_alpha",
        "torchrl.objectives.SACLoss",
        ("unified/fast/losses.py",),
        "the entropy temperature as SACLoss.forward computes it (exp of log_alpha, clamped)",
    ),
    Internal(
        "torchrl",
        "_alpha_loss",
        "torchrl.objectives.SACLoss",
        ("unified/fast/losses.py",),
        "the temperature's loss, as SACLoss.forward computes it",
    ),
    Internal(
        "torchrl",
        "_version",
        "torchrl.objectives.SACLoss",
        ("unified/fast/losses.py",),
        "which SAC the loss computes (2: no value network), the only one FastSACLoss writes out",
    ),
    Internal(
        "torchrl",
        "_entropy_coeff_map",
        "torchrl.objectives.ppo.PPOLoss",
        ("unified/fast/ppo_loss.py",),
        "FastClipPPOLoss.takes: a loss with per-head entropy coefficients (composite actions) is refused",
    ),
    Internal(
        "tensordict",
        "_kwargs",
        "tensordict.nn.TensorDictModule",
        ("unified/fast/ppo_loss.py",),
        "FastClipPPOLoss.takes: a module whose in_keys were given as a dict (keyword inputs) is refused",
    ),
    Internal(
        "torchrl",
        "_sources",
        "torchrl.objectives.SoftUpdate",
        ("unified/fast/losses.py",),
        "the online parameters SoftUpdate pairs with targets, for one fused lerp over all pairs",
    ),
    Internal(
        "torchrl",
        "_targets",
        "torchrl.objectives.SoftUpdate",
        ("unified/fast/losses.py",),
        "the target parameters SoftUpdate updates",
    ),
    Internal(
        "torch",
        "_foreach_lerp_",
        "torch",
        ("unified/fast/losses.py",),
        "one kernel for the soft update of every parameter pair",
    ),
    Internal(
        "tensordict",
        "TensorDictBase.from_any (patched)",
        "tensordict.base",
        ("unified/fast/shortcuts.py",),
        "hands a tensor back at once instead of asking whether it is a DataFrame (which imports pandas)",
    ),
    Internal(
        "hydra-core",
        "hydra._internal",
        "hydra._internal.hydra.Hydra.get_mode (patched)",
        ("unified/fast/shortcuts.py",),
        "skips the composition Hydra 1.3 runs only to read hydra.mode",
    ),
    # ---- the lean collector (unified/fast/collector.py)
    Internal(
        "torchrl",
        "_step",
        "torchrl.envs.EnvBase / TransformedEnv",
        ("unified/fast/collector.py",),
        "each step calls the env's own simulator step (a TransformedEnv's runs its transforms), "
        "not EnvBase.step's checks",
    ),
    Internal(
        "torchrl",
        "_reset",
        "torchrl.envs.EnvBase / TransformedEnv",
        ("unified/envs/atari.py", "unified/fast/collector.py"),
        "the envs that ended are reset by the env's own partial reset ('_reset'), transforms included; "
        "atari.py: the '_reset' mask of a partial reset, which envpool's own autoreset then answers",
    ),
    Internal(
        "torchrl",
        "_step_mdp",
        "torchrl.envs.EnvBase",
        ("unified/fast/collector.py",),
        "the env's own step_mdp, whose key lists (exclude_from_root, keys_from_next) are read once",
    ),
    Internal(
        "torchrl",
        "_supports_set_state",
        "torchrl.envs.EnvBase",
        ("unified/fast/collector.py",),
        "LeanCollector.takes refuses envs whose reset would be passed set_state",
    ),
    Internal(
        "torchrl",
        "_torchrl_native_autoreset",
        "torchrl.envs.EnvBase",
        ("unified/fast/collector.py",),
        "LeanCollector.takes refuses envs that reset themselves in step",
    ),
    Internal(
        "torchrl",
        "_compiled_step_and_maybe_reset",
        "torchrl.envs.EnvBase",
        ("unified/fast/collector.py",),
        "LeanCollector.takes refuses a compiled step_and_maybe_reset",
    ),
    Internal(
        "torchrl",
        "_post_step_mdp_hooks",
        "torchrl.envs.Transform",
        ("unified/fast/collector.py",),
        "LeanCollector.takes refuses transforms that change a step after step_mdp",
    ),
    Internal(
        "torchrl",
        "_undefined_n",
        "torchrl.data.Categorical",
        ("unified/fast/collector.py",),
        "a spec of undefined cardinality is left to its own rand()",
    ),
    Internal(
        "tensordict",
        "_tensordict",
        "tensordict.TensorDict",
        ("unified/fast/collector.py",),
        "a TensorDict's own dict of entries, read without a lookup per key",
    ),
    Internal(
        "tensordict",
        "_set_str",
        "tensordict.TensorDict",
        ("unified/fast/collector.py",),
        "writes a random action into the carrier without validating it",
    ),
    # ---- checkpoints: replay buffers saved without pickle, and the collector's open rollout
    Internal(
        "torchrl",
        "_carrier",
        "torchrl.collectors.Collector",
        ("unified/loop/checkpoint.py",),
        "the open rollout (next observations, recurrent and noise states) an exact resume continues; LeanCollector "
        "keeps its own under the same name",
    ),
    Internal(
        "torchrl",
        "_storage",
        "torchrl.data.LazyTensorStorage",
        ("unified/loop/buffer_store.py", "unified/algorithms/frame_storage.py"),
        "the storage's TensorDict, written chunk by chunk without pickle; FrameStackStorage keeps its fields there",
    ),
    Internal(
        "torchrl",
        "_len",
        "torchrl.data.LazyTensorStorage",
        ("unified/loop/buffer_store.py",),
        "a loaded storage's filled length",
    ),
    Internal(
        "torchrl",
        "_set_last_cursor",
        "torchrl.data.LazyTensorStorage",
        ("unified/loop/buffer_store.py",),
        "a loaded storage's last written row",
    ),
    Internal(
        "torchrl",
        "_rng",
        "torchrl.data.ReplayBuffer",
        ("unified/loop/checkpoint.py",),
        "a buffer's own sampling generator, when it has one, saved with the sampler state",
    ),
    Internal(
        "torchrl",
        "_cursor",
        "torchrl.data.replay_buffers.RoundRobinWriter",
        ("unified/loop/buffer_store.py",),
        "where the writer writes next (its state_dict keys)",
    ),
    Internal(
        "torchrl",
        "_write_count",
        "torchrl.data.replay_buffers.RoundRobinWriter",
        ("unified/algorithms/her.py", "unified/loop/buffer_store.py"),
        "how many rows the writer wrote (its state_dict keys); HER: which env copy and step each row holds",
    ),
    # ---- hindsight relabelling per env copy (unified/algorithms/her.py)
    Internal(
        "torchrl",
        "_sample_goal_indices",
        "torchrl.data.replay_buffers.HERReplayBuffer",
        ("unified/algorithms/her.py",),
        "the strategies' goal draw, run on each copy's time line; StreamHERReplayBuffer also overrides the hooks "
        "_build_episode_cache, _get_episode_range and _storage_cache_key that HERReplayBuffer._sample calls",
    ),
    Internal(
        "torchrl",
        "_terminated_key",
        "torchrl.data.replay_buffers.HERReplayBuffer",
        ("unified/algorithms/her.py",),
        "the terminated flag beside end_key that HERReplayBuffer also ends episodes at",
    ),
    # ---- the Atari adapter's envpool backend (unified/envs/atari.py)
    Internal(
        "torchrl",
        "_get_action_spec",
        "torchrl.envs.MultiThreadedEnvWrapper",
        ("unified/envs/atari.py",),
        "the envpool wrapper's spec builders, called under the gymnasium backend (its _make_specs picks old gym)",
    ),
    Internal(
        "torchrl",
        "_get_output_spec",
        "torchrl.envs.MultiThreadedEnvWrapper",
        ("unified/envs/atari.py",),
        "the envpool wrapper's spec builders, called under the gymnasium backend (its _make_specs picks old gym)",
    ),
    # ---- the gym adapter (unified/envs/gym.py) and env state
    Internal(
        "torchrl",
        "_gym_to_torchrl_spec_transform",
        "torchrl.envs.libs.gym",
        ("unified/envs/gym.py", "unified/envs/robotics.py"),
        "gymnasium spaces as TorchRL specs, as GymWrapper builds them",
    ),
    Internal(
        "torchrl",
        "_apply_to_composite",
        "torchrl.envs.transforms.transforms",
        ("unified/envs/gym.py",),
        "a transform's spec hook applied to every matching leaf, as TorchRL's transforms do",
    ),
    Internal(
        "torchrl",
        "_set_missing_tolerance",
        "torchrl.envs.transforms.utils",
        ("unified/envs/gym.py",),
        "a reset transform that tolerates keys the reset does not write, as TorchRL's do",
    ),
    Internal(
        "torchrl",
        "_call",
        "torchrl.envs.Transform",
        ("unified/envs/gym.py",),
        "the transform's own per-step function, run on the reset output",
    ),
    Internal(
        "tensordict",
        "_new_unsafe",
        "tensordict.TensorDict",
        ("unified/envs/gym.py", "unified/fast/collector.py"),
        "a TensorDict of tensors already of the specs' shapes, without re-checking them",
    ),
    Internal(
        "torchrl",
        "_memo",
        "torchrl.envs.VecGymEnvTransform",
        ("unified/envs/base.py",),
        "the reset observations of the envs that ended last step (GymWrapper's autoreset), saved with the env state",
    ),
    Internal(
        "dm-control",
        "_contexts",
        "dm_control.mujoco.Physics",
        ("unified/envs/dmc.py",),
        "the rendering context a loaded terrain (a height field) is uploaded to",
    ),
    Internal(
        "torch",
        "_buffers",
        "torch.nn.Module",
        ("unified/envs/base.py",),
        "a transform's own buffers (not its children's), saved with the env state",
    ),
    Internal(
        "gymnasium",
        "_viewers",
        "gymnasium.envs.mujoco.mujoco_rendering.MujocoRenderer",
        ("unified/envs/gym.py",),
        "the cameras a MuJoCo env rendered with, saved with the env state",
    ),
    Internal(
        "gymnasium",
        "_get_viewer",
        "gymnasium.envs.mujoco.mujoco_rendering.MujocoRenderer",
        ("unified/envs/gym.py",),
        "a camera made on load, to put its saved pose back",
    ),
    # ---- the rest
    Internal(
        "torch",
        "_foreach_norm",
        "torch",
        ("unified/loop/nonfinite.py",),
        "every tensor's norm in one kernel: the nan / inf check after each update",
    ),
    Internal(
        "omegaconf",
        "omegaconf._utils",
        "omegaconf._utils.get_yaml_loader",
        ("unified/common/safe_io.py",),
        "OmegaConf's own YAML loader (its float and key rules), over which only safe tags are allowed",
    ),
    Internal(
        "torch",
        "_get_file_writer",
        "torch.utils.tensorboard.SummaryWriter",
        ("unified/loggers/tensorboard.py",),
        "an encoded video summary (SummaryWriter.add_video needs moviepy)",
    ),
    Internal(
        "torchrl",
        "_mlflow_kwargs",
        "torchrl.record.loggers.MLFlowLogger",
        ("unified/loggers/mlflow.py",),
        "the experiment name TorchRL's logger was given",
    ),
    Internal(
        "optuna",
        "_storage",
        "optuna.Study",
        ("unified/sweeps.py",),
        "marks a killed trial failed (optuna 2.10 has no public call for it)",
    ),
    Internal(
        "optuna", "_trial_id", "optuna.trial.FrozenTrial", ("unified/sweeps.py",), "the trial's id in the storage"
    ),
)


def installed_versions(libraries=tuple(TESTED)) -> dict[str, Optional[str]]:
    out = {}
    for name in libraries:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _base(version: Optional[str]) -> Optional[str]:
    return None if version is None else version.split("+")[0]  # 2.13.0+cpu is 2.13.0


_WARNED: list[str] = []


def fast_paths_supported(versions: Optional[dict] = None) -> bool:
    """Whether the fast paths may run here: torch, torchrl and tensordict at the versions they were tested on.
    Otherwise one warning line (once per process) and False: the stock path runs."""
    versions = installed_versions(FAST_PATH_LIBRARIES) if versions is None else versions
    other = [
        f"{name} {versions.get(name)}" for name in FAST_PATH_LIBRARIES if _base(versions.get(name)) != TESTED[name]
    ]
    if not other:
        return True
    message = (
        f"unified.fast: the fast paths were tested on {', '.join(f'{n} {TESTED[n]}' for n in FAST_PATH_LIBRARIES)}, "
        f"not {', '.join(other)}; running TorchRL's stock modules (as fast=false)"
    )
    if message not in _WARNED:
        _WARNED.append(message)
        warnings.warn(message, RuntimeWarning, stacklevel=2)
    return False
