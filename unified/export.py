"""`unified-export RUN [--format torchscript|onnx] [--out FILE]`: a run's greedy policy as one file that runs with
torch alone (TorchScript) or onnxruntime alone (ONNX); user mistakes are one line on stderr and exit status 2.

The exported module is plain torch: the observation preprocessing (`ObservationPreprocessing`), the policy's own
networks taken out of their TensorDict wrappers (`KeyedStep`), and the deterministic head mode=eval acts with
(`ArgmaxHead`, `TanhNormalModeHead`, `TanhSquashHead`). It is checked against the real TorchRL policy, under
ExplorationType.DETERMINISTIC, on the env's own observations before anything is written. docs/export.md says how
to run the file.
"""

from __future__ import annotations

import argparse
import inspect
import io
import json
import os
import warnings
from pathlib import Path
from typing import Optional, Sequence

import torch
from tensordict.nn import ProbabilisticTensorDictModule, TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torch.distributions import Categorical as CategoricalDist
from torchrl.modules import (
    AdditiveGaussianModule,
    EGreedyModule,
    OrnsteinUhlenbeckProcessModule,
    QValueModule,
    TanhModule,
    TanhNormal,
)

from unified.common.console import console_main
from unified.common.errors import UserError, short
from unified.common.specs import is_discrete, num_actions
from unified.networks.critics import squash_action

FORMATS = {"torchscript": ".pt", "onnx": ".onnx"}
METADATA_NAME = "unified.json"  # TorchScript: the extra file's name; ONNX: the metadata_props key
EXPORT_VERSION = 1  # the metadata's layout (docs/export.md)
ONNX_OPSET = 17
INSTALL_HINT = "pip install unified[export]"
USAGE = "usage: unified-export RUN [--format torchscript|onnx] [--out FILE]"
HELP = f"""{USAGE}

Writes the greedy policy of a run's newest checkpoint (or of a checkpoints/ckpt_* folder) as one file:
  RUN              a run folder (its newest checkpoint) or one of its checkpoints/ckpt_* folders
  --format F       torchscript (default: runs with torch alone) or onnx (runs with onnxruntime alone; {INSTALL_HINT})
  --out FILE       where to write (default RUN/policy.pt or RUN/policy.onnx, else policy_1..., never overwritten)
What the file takes and returns, its metadata and how to run it: docs/export.md"""
# mode=eval acts under ExplorationType.DETERMINISTIC, where these add nothing: the export leaves them out
EXPLORATION_MODULES = (EGreedyModule, AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule)
CHECK_STEPS = 64  # env steps whose actions the export must reproduce before it is written


# ---------------------------------------------------------------------------- the exported module's parts
class ObservationPreprocessing(nn.Module):
    """What is done to an observation before the policy's networks: nothing (the networks cast and scale images
    themselves), or env.normalize_obs's statistics folded in as buffers `loc` and `scale`: clip((x - loc) / scale,
    -clip, clip), the same float32 operations as unified.envs.normalization, so that the exported file carries them."""

    def __init__(self, loc: Optional[torch.Tensor] = None, scale: Optional[torch.Tensor] = None, clip: float = 0.0):
        super().__init__()
        self.normalized, self.clip = loc is not None, float(clip)
        if self.normalized:
            self.register_buffer("loc", loc.clone())
            self.register_buffer("scale", scale.clone())

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        if not self.normalized:
            return observation
        return ((observation.float() - self.loc) / self.scale).clamp(-self.clip, self.clip)


class KeyedStep(nn.Module):
    """One TensorDictModule's inner module: reads its in_keys from, and writes its out_keys into, a dict of tensors."""

    def __init__(self, module: nn.Module, in_keys: Sequence, out_keys: Sequence):
        super().__init__()
        self.module, self.in_keys, self.out_keys = module, list(in_keys), list(out_keys)

    def forward(self, values: dict) -> None:
        out = self.module(*(values[key] for key in self.in_keys))
        out = out if isinstance(out, tuple) else (out,)
        values.update(zip(self.out_keys, out))


class ArgmaxHead(KeyedStep):
    """The greedy discrete action as an int64 index: QValueModule's argmax over Q-values, or a Categorical's mode
    (the argmax of its probabilities, softmax first as torch's Categorical computes it)."""

    def __init__(self, in_key, softmax: bool):
        super().__init__(nn.Identity(), [in_key], ["action"])
        self.softmax = softmax

    def forward(self, values: dict) -> None:
        scores = values[self.in_keys[0]]
        scores = torch.softmax(scores, -1) if self.softmax else scores
        values["action"] = scores.argmax(-1).to(torch.int64)


class TanhNormalModeHead(KeyedStep):
    """TorchRL's TanhNormal under DETERMINISTIC (its deterministic_sample): tanh of the mean, clamped inside (-1, 1)
    as its safe tanh does, then mapped onto [low, high] by the affine transform it applies."""

    def __init__(self, in_key, low: torch.Tensor, high: torch.Tensor, safe_tanh: bool):
        super().__init__(nn.Identity(), [in_key], ["action"])
        self.register_buffer("mid", (high + low) / 2)
        self.register_buffer("half_range", (high - low) / 2)
        self.safe_tanh = safe_tanh

    def forward(self, values: dict) -> None:
        action = values[self.in_keys[0]].tanh()
        if self.safe_tanh:
            lim = 1.0 - torch.finfo(action.dtype).resolution
            action = action.clamp(-lim, lim)
        values["action"] = self.mid + self.half_range * action


class TanhSquashHead(KeyedStep):
    """TorchRL's TanhModule (DDPG's and TD3's actor output) on a plain tensor."""

    def __init__(self, squash: TanhModule):
        super().__init__(nn.Identity(), list(squash.in_keys), list(squash.out_keys))
        self.squash = squash

    def forward(self, values: dict) -> None:
        values[self.out_keys[0]] = squash_action(self.squash, values[self.in_keys[0]])


class ExportedPolicy(nn.Module):
    """Observation tensor(s) -> action, batch first: `input_names` in order (each also by name), one tensor out."""

    def __init__(self, input_names: list[str], in_keys: list, steps: list[KeyedStep]):
        super().__init__()
        self.input_names, self.in_keys = list(input_names), list(in_keys)
        self.preprocessing = nn.ModuleList(ObservationPreprocessing() for _ in self.in_keys)
        self.steps = nn.ModuleList(steps)

    def forward(self, *observations: torch.Tensor) -> torch.Tensor:
        values = {key: prep(obs) for key, prep, obs in zip(self.in_keys, self.preprocessing, observations)}
        for step in self.steps:
            step(values)
        return values["action"]

    def named_forward(self):
        """`forward` with one named parameter per input: torch.jit.trace names the traced graph's inputs after the
        signature it reads (hand-written because neither torch nor tensordict gives a module named tensor inputs)."""
        signature = inspect.Signature(
            [inspect.Parameter(name, inspect.Parameter.POSITIONAL_OR_KEYWORD) for name in self.input_names]
        )

        def forward(*args, **kwargs):
            return ExportedPolicy.forward(self, *signature.bind(*args, **kwargs).args)

        forward.__signature__ = signature
        return forward


# ---------------------------------------------------------------------------- out of the TensorDict wrappers
def _input_name(key) -> str:
    name = "_".join(key) if isinstance(key, tuple) else str(key)
    if not name.isidentifier():
        raise UserError(f"observation key {short(key)} cannot name an input; export needs identifier-like keys")
    return name


def _leaves(module: TensorDictModuleBase) -> list:
    """The modules a TensorDictSequential runs, in order, nested sequences flattened."""
    if isinstance(module, TensorDictSequential):
        return [leaf for sub in module.module for leaf in _leaves(sub)]
    learner = getattr(module, "learner", None)  # DAgger's mixture acts as its learner under DETERMINISTIC
    if learner is not None and isinstance(learner, TensorDictModuleBase):
        return _leaves(learner)
    return [module]


def _head(leaf: ProbabilisticTensorDictModule, what: str) -> KeyedStep:
    dist, kwargs = leaf.distribution_class, dict(leaf.distribution_kwargs or {})
    if dist is CategoricalDist and list(leaf.in_keys) == ["logits"]:
        return ArgmaxHead("logits", softmax=True)
    if dist is TanhNormal and not kwargs.get("tanh_loc", False):
        low, high = torch.as_tensor(kwargs.get("low", -1.0)), torch.as_tensor(kwargs.get("high", 1.0))
        loc_key = leaf.dist_keys[0] if hasattr(leaf, "dist_keys") else list(leaf.in_keys)[0]
        return TanhNormalModeHead(loc_key, low.float(), high.float(), bool(kwargs.get("safe_tanh", True)))
    raise UserError(
        f"{what}: its policy samples a {dist.__name__}; export supports Categorical and TanhNormal policies"
    )


def exported_module(policy: TensorDictModuleBase, in_keys: Optional[list] = None, what: str = "the policy"):
    """The plain torch module that acts as `policy` does under ExplorationType.DETERMINISTIC, reading `in_keys`
    (default the policy's own in_keys) as its inputs and returning the action."""
    steps: list[KeyedStep] = []
    for leaf in _leaves(policy):
        if isinstance(leaf, EXPLORATION_MODULES):
            continue
        if isinstance(leaf, QValueModule):
            steps.append(ArgmaxHead(leaf.in_keys[0], softmax=False))
        elif isinstance(leaf, TanhModule):
            steps.append(TanhSquashHead(leaf))
        elif isinstance(leaf, ProbabilisticTensorDictModule):
            steps.append(_head(leaf, what))
        elif type(leaf).__name__ == "LSTMModule" or isinstance(getattr(leaf, "module", None), nn.LSTM):
            raise UserError(f"{what} is recurrent (network=lstm); export supports feed-forward policies")
        elif isinstance(leaf, TensorDictModule) and isinstance(leaf.module, nn.Module):
            steps.append(KeyedStep(leaf.module, leaf.in_keys, leaf.out_keys))
        else:
            raise UserError(f"{what} holds a {type(leaf).__name__}, which export does not know; nothing was written")
    if not steps or "action" not in steps[-1].out_keys:
        raise UserError(f"{what} writes no action; nothing was written")
    in_keys = list(policy.in_keys if in_keys is None else in_keys)
    in_keys = [k for k in in_keys if k not in ("is_init",)]
    module = ExportedPolicy([_input_name(k) for k in in_keys], in_keys, steps)
    return module.eval()


# ---------------------------------------------------------------------------- writing the file
def trace(module: ExportedPolicy, example: Sequence[torch.Tensor]) -> torch.jit.ScriptModule:
    module.forward = module.named_forward()
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # TracerWarnings: the self-check on another batch size catches a real one
            return torch.jit.trace(module, example_kwarg_inputs=dict(zip(module.input_names, example)))
    finally:
        del module.forward


def torchscript_bytes(module: ExportedPolicy, example, metadata: dict) -> tuple[bytes, object]:
    traced = trace(module, example)
    buf = io.BytesIO()
    torch.jit.save(traced, buf, _extra_files={METADATA_NAME: json.dumps(metadata, indent=1)})
    return buf.getvalue(), traced


def onnx_bytes(module: ExportedPolicy, example, metadata: dict) -> bytes:
    try:
        import onnx
    except ImportError:
        raise UserError(f"--format onnx needs the onnx package; {INSTALL_HINT}") from None
    names = module.input_names
    axes = {name: {0: "batch"} for name in [*names, "action"]}
    buf = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter(
            "ignore"
        )  # the legacy exporter's deprecation: it needs no onnxscript, so it works offline
        module.forward = module.named_forward()
        try:
            torch.onnx.export(
                module,
                tuple(example),
                buf,
                dynamo=False,
                input_names=names,
                output_names=["action"],
                dynamic_axes=axes,
                opset_version=ONNX_OPSET,
            )
        finally:
            del module.forward
    model = onnx.load_from_string(buf.getvalue())
    entry = model.metadata_props.add()
    entry.key, entry.value = METADATA_NAME, json.dumps(metadata, indent=1)
    return model.SerializeToString()


def write_new(path: Path, data: bytes) -> None:
    """Writes `path`, which must not exist: a temporary file linked into place, so nothing is ever overwritten."""
    tmp = path.parent / f".{path.name}.tmp{os.getpid()}"
    try:
        tmp.write_bytes(data)
        try:
            os.link(tmp, path)
        except FileExistsError:
            raise UserError(f"--out {path} already exists and exports never overwrite; pass another --out") from None
        except OSError:  # a file system without hard links
            if path.exists():
                raise UserError(
                    f"--out {path} already exists and exports never overwrite; pass another --out"
                ) from None
            os.rename(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def output_path(run_dir: Path, fmt: str, out: Optional[str]) -> Path:
    suffix = FORMATS[fmt]
    if out is not None:
        path = Path(out).expanduser()
        if path.exists():
            raise UserError(f"--out {out} already exists and exports never overwrite; pass another --out or remove it")
        if not path.parent.is_dir():
            raise UserError(f"--out {out}: folder {path.parent} does not exist; create it or pass another --out")
        return path
    path, n = run_dir / f"policy{suffix}", 0
    while path.exists():
        n += 1
        path = run_dir / f"policy_{n}{suffix}"
    return path


def action_metadata(action_spec) -> dict:
    if is_discrete(action_spec):
        return {"kind": "discrete", "n": num_actions(action_spec), "dtype": "int64", "shape": []}
    space = action_spec.space
    return {
        "kind": "continuous",
        "dtype": str(action_spec.dtype).removeprefix("torch."),
        "shape": list(action_spec.shape[-1:]),
        "low": space.low.flatten().tolist(),
        "high": space.high.flatten().tolist(),
    }


def check_matches(module: nn.Module, observations: Sequence[torch.Tensor], expected: torch.Tensor, discrete: bool):
    """The exported module's actions on recorded observations against the real policy's (a bug if they differ)."""
    with torch.no_grad():
        got = module(*observations)
    if discrete:
        want = expected.argmax(-1) if expected.shape != got.shape else expected
        ok = got.dtype == torch.int64 and torch.equal(got, want.to(torch.int64))
    else:
        ok = got.shape == expected.shape and float((got - expected).abs().max()) < 1e-5
    if not ok:
        raise RuntimeError("the exported policy acts differently from the checkpoint's policy; nothing was written")


# ---------------------------------------------------------------------------- a run folder's policy
def export_run(source: str | Path, fmt: str = "torchscript", out: Optional[str] = None) -> tuple[Path, dict]:
    """Exports the greedy policy of a run folder or checkpoint folder; returns the new file and its metadata."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from unified.config.run_folder import load_run_config, locate
    from unified.envs.base import is_pixel_env, observation_keys, observation_shapes
    from unified.loop.experiment import EVAL_SEED_OFFSET, Experiment
    from unified.networks.base import is_recurrent

    if fmt not in FORMATS:
        raise UserError(f"--format {short(fmt)} is unknown; pass --format torchscript or --format onnx")
    if fmt == "onnx":
        try:
            import onnx  # noqa: F401
        except ImportError:
            raise UserError(f"--format onnx needs the onnx package; {INSTALL_HINT}") from None
    run_dir, checkpoint = locate(source)
    cfg = load_run_config(run_dir)
    if is_recurrent(cfg.network):
        raise UserError(
            f"{run_dir}'s policy is recurrent (network={cfg.network.name}); export supports feed-forward policies"
        )
    path = output_path(run_dir, fmt, out)
    cfg.device, cfg.env.num_envs, cfg.env.eval_num_envs = "cpu", 1, 1
    cfg.fast = False  # TorchRL's stock modules, whose parts are taken apart below (the same weights either way)
    experiment = Experiment(cfg, run_dir)
    experiment.load_weights(str(checkpoint), full=False)
    policy = experiment.algo.collect_policy
    policy.eval()
    keys = list(observation_keys(experiment.env))  # dict observations: one input per key, in the policy's order
    module = exported_module(policy, keys, what=f"{run_dir}'s policy")
    normalization = None if experiment.normalization is None or not cfg.env.normalize_obs else experiment.normalization
    if normalization is not None:  # the exported file normalises as mode=eval's env does, with the saved statistics
        from unified.envs.normalization import CLIP_OBSERVATION

        loc, scale = normalization.loc_scale()
        module.preprocessing[keys.index("observation")] = ObservationPreprocessing(loc, scale, CLIP_OBSERVATION)
    env = experiment.eval_env
    env.set_seed(cfg.seed + EVAL_SEED_OFFSET)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(CHECK_STEPS, policy, break_when_any_done=False).reshape(-1)
    env.close()
    experiment.env.close()
    from unified.envs.normalization import RAW_OBSERVATION

    # the env's own observations (env.normalize_obs keeps them beside the normalised "observation")
    observed = [RAW_OBSERVATION if normalization is not None and key == "observation" else key for key in keys]
    observations = [rollout[key] for key in observed]
    discrete = is_discrete(experiment.algo.action_spec)
    check_matches(module, observations, rollout["action"], discrete)
    shapes = observation_shapes(env)
    metadata = {
        "unified_export": EXPORT_VERSION,
        "format": fmt,
        "env": cfg.env.name,
        "algo": cfg.algo.name,
        "network": cfg.network.name,
        "checkpoint": str(checkpoint.relative_to(run_dir)),
        "inputs": [
            {
                "name": _input_name(key),
                "shape": list(shapes[key]),
                "dtype": str(env.observation_spec[name].dtype).removeprefix("torch."),
            }
            for key, name in zip(keys, observed)
        ],
        "frame_stack": int(cfg.env.frame_stack),
        "frame_stack_axis": (-3 if is_pixel_env(env) else -1) if cfg.env.frame_stack > 1 else None,
        "normalization": None  # env.normalize_obs: clip((observation - loc) / scale, -clip, clip), done inside
        if normalization is None
        else {"loc": loc.tolist(), "scale": scale.tolist(), "clip": CLIP_OBSERVATION},
        "output": "action",
        "action": action_metadata(experiment.algo.action_spec),
    }
    example = [observation[:2] for observation in observations]
    if fmt == "torchscript":
        data, traced = torchscript_bytes(module, example, metadata)
        check_matches(traced, observations, rollout["action"], discrete)  # another batch size than the trace's
    else:
        data = onnx_bytes(module, example, metadata)
    write_new(path, data)
    return path, metadata


# ---------------------------------------------------------------------------- the command
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, as every unified command
        raise UserError(f"{message}; {USAGE}")


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = _Parser(prog="unified-export", add_help=False)
    parser.add_argument("run")
    parser.add_argument("--format", default="torchscript")
    parser.add_argument("--out", default=None)
    return parser.parse_args(argv)


def main(argv: Optional[list[str]] = None) -> None:
    def body(args: list[str]):
        parsed = parse_args(args)
        return export_run(parsed.run, parsed.format, parsed.out)

    exported = console_main("unified-export", HELP, argv, body)
    if exported is None:
        return
    path, metadata = exported
    inputs = ", ".join(
        f"{i['name']} {i['dtype']}[batch, {', '.join(map(str, i['shape']))}]" for i in metadata["inputs"]
    )
    print(f"exported {metadata['algo']} on {metadata['env']} ({metadata['format']}): {path}")
    print(f"inputs: {inputs}; output: action ({metadata['action']['kind']}); run it as docs/export.md shows")


if __name__ == "__main__":
    main()
