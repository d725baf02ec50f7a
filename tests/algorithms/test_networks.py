"""Networks: the registry's capabilities, discovery, and the fast paths (unified.fast.acting,
built with fast=true) checked against the stock modules that fast=false builds instead."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.modules import LSTMModule

from unified.fast import accelerate_modules
from unified.fast.acting import FramePool, StepLSTMModule
from unified.networks import NETWORKS, build_network

from conftest import compose_config


def lstm_modules(net) -> list:
    return [m for m in net.modules() if isinstance(m, LSTMModule)]


@pytest.mark.parametrize("layers", [1, 2])
@pytest.mark.parametrize("shape", [[3], [2, 3], []])
def test_step_lstm_module_steps_as_torchrl_lstm_module(layers, shape):
    """network=lstm, one step (collection) with fast=true (StepLSTMModule) and fast=false (LSTMModule),
    the same weights: the same outputs and next states, episode starts (is_init) zeroing the stored
    states, and zero states when the tensordict has none yet."""
    cfg = compose_config(
        ["network=lstm", "network.hidden_size=7", f"network.num_layers={layers}", "network.hidden=[6]"]
    )
    torch.manual_seed(0)
    fast, stock = (build_network(cfg.network, (5,), 4, "y") for _ in range(2))
    accelerate_modules(fast)
    assert [type(m) for m in lstm_modules(fast)] == [StepLSTMModule] and [type(m) for m in lstm_modules(stock)] == [
        LSTMModule
    ]
    stock.load_state_dict(fast.state_dict())
    td = TensorDict(
        {
            "observation": torch.randn(*shape, 5),
            "y_h": torch.randn(*shape, layers, 7),
            "y_c": torch.randn(*shape, layers, 7),
            "is_init": torch.rand(*shape, 1) < 0.5,
        },
        batch_size=shape,
    )
    out_keys = ["y", ("next", "y_h"), ("next", "y_c")]
    for inputs in (td, td.exclude("y_h", "y_c")):
        ours, theirs = fast(inputs.clone()), stock(inputs.clone())
        for key in out_keys:
            assert ours[key].shape == theirs[key].shape
            torch.testing.assert_close(ours[key], theirs[key])
    if td["is_init"].any():  # a fresh episode's step ignores the state stored before it
        fresh = td["is_init"].squeeze(-1)
        zeroed = td.clone()
        zeroed["y_h"][fresh] = 0.0
        zeroed["y_c"][fresh] = 0.0
        torch.testing.assert_close(fast(td.clone())["y"], fast(zeroed)["y"])


@pytest.mark.parametrize("network", ["cnn", "lstm"])
@pytest.mark.parametrize("k, frame", [(2, (2, 40, 40)), (3, (1, 83, 85))])
def test_frame_pool_encoders_match_avg_pool_encoders(network, k, frame):
    """network.downsample=k with fast=true (FramePool) and fast=false (nn.AvgPool2d on the frames scaled
    to [0, 1]), the same weights: the same outputs for uint8 and float frames."""
    cfg = compose_config(
        [f"network={network}", "network.encoder=nips", f"network.downsample={k}", "network.hidden=[8]"]
    )
    torch.manual_seed(0)
    fast, stock = (build_network(cfg.network, frame, 3, "y") for _ in range(2))
    accelerate_modules(fast)
    pools = [[type(m) for m in net.modules() if isinstance(m, (FramePool, nn.AvgPool2d))] for net in (fast, stock)]
    assert pools == [[FramePool], [nn.AvgPool2d]]
    stock.load_state_dict(fast.state_dict())
    frames = torch.randint(0, 256, (6, *frame), dtype=torch.uint8)
    for observation in (frames, frames.float() / 255.0):
        td = TensorDict({"observation": observation, "is_init": torch.ones(6, 1, dtype=torch.bool)}, [6])
        torch.testing.assert_close(fast(td.clone())["y"], stock(td.clone())["y"])


def test_every_network_declares_its_capabilities():
    """Importing unified.networks imported every module in it (those that register nothing too) and
    registered the kinds; each declares the two capabilities algorithms accept or refuse."""
    import pkgutil
    import sys

    import unified.networks

    modules = {m.name for m in pkgutil.iter_modules(unified.networks.__path__)}
    assert {"base", "heads", "critics"} < modules
    assert all(f"unified.networks.{name}" in sys.modules for name in modules)
    assert set(NETWORKS) == {"auto", "mlp", "cnn", "lstm", "dict"}
    capabilities = {
        name: (
            NETWORKS[name].target.recurrent,
            NETWORKS[name].target.image_input,
            NETWORKS[name].target.takes_images,
            NETWORKS[name].target.chooses,
            NETWORKS[name].target.takes_dicts,
        )
        for name in NETWORKS
    }
    assert capabilities == {
        "mlp": (False, False, False, False, False),
        "cnn": (False, True, False, False, False),
        "lstm": (True, False, True, False, False),
        "auto": (False, False, False, True, False),
        "dict": (False, False, False, False, True),
    }
    goal = {"observation": (4,), "desired_goal": (2,)}
    takes = {
        name: tuple(NETWORKS[name].target.takes(shape) for shape in [(3, 36, 36), (4,), goal]) for name in NETWORKS
    }
    assert takes == {
        "mlp": (False, True, False),
        "cnn": (True, False, False),
        "lstm": (True, True, False),
        "auto": (True, True, True),
        "dict": (False, False, True),
    }


def test_auto_schema_holds_every_field_of_the_networks_it_picks():
    """So that any network.KEY=VALUE of the picked network composes with network=auto."""
    import dataclasses

    auto = NETWORKS["auto"].target
    fields = {f.name for f in dataclasses.fields(NETWORKS["auto"].config)}
    for shape in [(3, 36, 36), (4,), {"observation": (4,), "desired_goal": (2,)}]:
        chosen = NETWORKS[auto.choose(shape)]
        assert chosen.target.takes(shape) and not chosen.target.chooses
        assert {f.name for f in dataclasses.fields(chosen.config)} <= fields


@pytest.mark.parametrize(
    "overrides, shape, expected",
    [
        ([], (3, 36, 36), {"name": "cnn", "hidden": [512], "activation": "relu", "encoder": "nature", "downsample": 1}),
        ([], (4,), {"name": "mlp", "hidden": [64, 64], "activation": "tanh"}),
        (
            ["network.hidden=[32]", "network.encoder=nips"],
            (3, 36, 36),
            {"name": "cnn", "hidden": [32], "activation": "relu", "encoder": "nips", "downsample": 1},
        ),
        (["network.hidden=[32]", "network.encoder=nips"], (4,), {"name": "mlp", "hidden": [32], "activation": "tanh"}),
        # a value equal to the other candidate's default is still the user's
        (
            ["network.hidden=[64,64]", "network.activation=tanh"],
            (3, 36, 36),
            {"name": "cnn", "hidden": [64, 64], "activation": "tanh", "encoder": "nature", "downsample": 1},
        ),
    ],
)
def test_auto_resolves_to_the_concrete_network_with_its_own_defaults(overrides, shape, expected):
    from omegaconf import OmegaConf

    from unified.networks.base import resolve_network

    cfg = compose_config(overrides)  # network=auto is the default
    assert cfg.network.name == "auto"
    resolved = resolve_network(cfg.network, shape)
    assert OmegaConf.to_container(resolved) == {**expected, "log_std_init": None}  # the actor's scale: a head's
    assert OmegaConf.get_type(resolved) is NETWORKS[expected["name"]].config
    explicit = compose_config([f"network={expected['name']}"]).network
    assert resolve_network(explicit, shape) is explicit  # a concrete choice is left as it is
    # building from the auto config builds the chosen network
    net = build_network(cfg.network, shape, 3, "y")
    td = TensorDict(
        {"observation": torch.zeros(2, *shape, dtype=torch.uint8 if len(shape) == 3 else torch.float32)}, [2]
    )
    assert net(td)["y"].shape == (2, 3)


@pytest.mark.parametrize(
    "network, env, message",
    [
        (
            "mlp",
            ["env=catch", "env.size=36"],
            "network=mlp cannot take env=catch's image observations [3, 36, 36]; use network=cnn|lstm or network=auto",
        ),
        (
            "cnn",
            ["env=cartpole"],
            "network=cnn cannot take env=cartpole's vector observations [4]; use network=mlp|lstm or network=auto",
        ),
    ],
)
def test_a_network_that_cannot_take_the_observations_is_one_line_exit_2(tmp_path, network, env, message):
    from conftest import run_main

    result = run_main(
        f"network={network}",
        *env,
        "train.frames=64",
        "progress=none",
        f"hydra.run.dir={tmp_path / 'run'}",
        cwd=tmp_path,
    )
    assert result.returncode == 2
    assert result.stderr.strip() == f"unified-run: error: {message}"
    assert not (tmp_path / "run").exists()


def test_a_network_kind_without_build_is_refused_when_defined():
    import pytest

    from unified.networks.base import Network

    with pytest.raises(TypeError, match="defines no build"):
        type("Unbuildable", (Network,), {})


def test_log_std_init_gives_one_learned_scale_in_every_state():
    """network.log_std_init=-2 (SB3's option): the continuous actor's scale is exp(-2) in every state, a parameter
    the loss trains, and the fast path (unified.fast.acting) draws what the stock actor draws."""
    from torchrl.data import Bounded
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from unified.fast.acting import TanhNormalSampler
    from unified.networks.heads import make_actor

    cfg = compose_config(["network=mlp", "network.log_std_init=-2"]).network
    spec = Bounded(-2.0, 2.0, shape=(3,))
    actor = make_actor(cfg, (5,), spec)
    obs = torch.randn(7, 5)
    with set_exploration_type(ExplorationType.RANDOM):
        torch.manual_seed(0)
        out = actor(TensorDict({"observation": obs}, [7]))
        assert torch.allclose(out["scale"], torch.full((7, 3), torch.tensor(-2.0).exp().item()))
        out["action_log_prob"].sum().backward()
        scale_params = [p for name, p in actor.named_parameters() if "state_independent_scale" in name]
        assert len(scale_params) == 1 and scale_params[0].grad is not None and scale_params[0].grad.abs().sum() > 0
        assert TanhNormalSampler.takes(actor)
        sampler = TanhNormalSampler(actor, spec.space.low, spec.space.high)
        torch.manual_seed(0)
        quick = sampler(TensorDict({"observation": obs}, [7]))
        assert torch.allclose(quick["action"], out["action"], atol=1e-6)
        assert torch.allclose(quick["action_log_prob"], out["action_log_prob"], atol=1e-5)
    default = make_actor(compose_config(["network=mlp"]).network, (5,), spec)
    assert not any("state_independent_scale" in name for name, _ in default.named_parameters())
