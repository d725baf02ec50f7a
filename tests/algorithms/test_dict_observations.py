"""Dict observations (env=robotics): network=auto builds one encoder per key and joins them, every algorithm
trains a few frames on FetchReach and PointMaze with the dict kept, and networks that take one tensor refuse
it in one line."""

from __future__ import annotations

import csv
import math

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torch import nn
from torchrl.data import Categorical

from unified.algorithms.dqn import DQN
from unified.common.errors import UserError
from unified.networks import build_network
from unified.networks.auto import AutoConfig
from unified.networks.base import build_trunk, resolve_network
from unified.networks.cnn import ConvEncoder
from unified.networks.dict_obs import DictBody

from conftest import TINY, compose_config, run_config

pytest.importorskip("gymnasium_robotics", reason="gymnasium-robotics is not installed")

SHAPES = {"observation": (10,), "desired_goal": (3,), "camera": (3, 36, 36)}


def auto_config(**fields):
    return OmegaConf.merge(OmegaConf.structured(AutoConfig), fields)


def test_auto_builds_one_encoder_per_key_and_joins_them():
    cfg = auto_config(hidden=[32], encoder="nips")
    assert resolve_network(cfg, SHAPES).name == "dict"
    net = build_network(cfg, SHAPES, 5, "logits")
    assert list(net.in_keys) == list(SHAPES) and list(net.out_keys) == ["logits"]
    body = net.module
    assert isinstance(body, DictBody)
    vector, goal, image = body.encoders.encoders
    assert isinstance(vector, nn.Identity) and isinstance(goal, nn.Identity) and isinstance(image, ConvEncoder)
    assert body.encoders.out_features == 10 + 3 + image.out_features
    assert body.head[0].in_features == body.encoders.out_features  # the MLP reads the joined features
    td = TensorDict(
        {
            "observation": torch.randn(4, 10),
            "desired_goal": torch.randn(4, 3),
            "camera": torch.randint(0, 256, (4, 3, 36, 36), dtype=torch.uint8),
        },
        batch_size=[4],
    )
    assert net(td)["logits"].shape == (4, 5)
    # each key reaches the output through its own encoder: changing only the goal changes the logits
    other = td.clone()
    other["desired_goal"] += 1.0
    assert not torch.allclose(net(td)["logits"], net(other)["logits"])


def test_trunk_of_dict_observations():
    trunk = build_trunk(auto_config(hidden=[16, 8]), {"observation": (4,), "desired_goal": (2,)})
    td = TensorDict({"observation": torch.randn(3, 4), "desired_goal": torch.randn(3, 2)}, batch_size=[3])
    assert trunk(td)["trunk"].shape == (3, 8) and trunk.out_features == 8


def test_dqn_on_dict_observations():
    """No robotics task has discrete actions: DQN's Q-network on a dict shape, built and acting."""
    cfg = compose_config(["algo=dqn", "env=catch"])
    shapes = {"observation": (4,), "desired_goal": (2,)}
    dqn = DQN(cfg.algo, resolve_network(auto_config(), shapes), shapes, Categorical(3), torch.device("cpu"))
    assert list(dqn.qnet.in_keys) == ["observation", "desired_goal"]
    td = dqn.qnet(TensorDict({"observation": torch.randn(5, 4), "desired_goal": torch.randn(5, 2)}, batch_size=[5]))
    assert td["action_value"].shape == (5, 3)


@pytest.mark.parametrize("network", ["mlp", "cnn"])
def test_one_tensor_networks_refuse_dict_observations(tmp_path, network):
    with pytest.raises(UserError, match="dict observations") as err:
        run_config(["env=robotics", "algo=ppo", f"network={network}", *TINY], tmp_path / "run")
    assert "\n" not in str(err.value) and "network=dict" in str(err.value)


ALGOS = {
    "sac": ["algo=sac", "algo.learning_starts=32", "algo.batch_size=16"],
    "td3": ["algo=td3", "algo.learning_starts=32", "algo.batch_size=16"],
    "ddpg": ["algo=ddpg", "algo.learning_starts=32", "algo.batch_size=16"],
    "ppo": ["algo=ppo", "algo.steps_per_batch=16"],
    "a2c": ["algo=a2c"],
    "a2c_replay": ["algo=a2c", "algo.replay=true", "algo.learning_starts=32", "algo.batch_size=16"],  # each key stored
    "reinforce": ["algo=reinforce"],
}


@pytest.mark.parametrize("env_id", ["FetchReach-v4", "PointMaze_UMaze-v3"])
@pytest.mark.parametrize("algo", list(ALGOS))
def test_every_algorithm_trains_on_dict_observations(tmp_path, algo, env_id):
    overrides = ["env=robotics", f"env.id={env_id}", "env.max_steps=20", "env.num_envs=2"]
    run_dir = tmp_path / "run"
    summary = run_config([*overrides, *TINY, "train.frames=96", "eval.steps=20", *ALGOS[algo]], run_dir)
    assert summary["frames"] >= 96 and summary["network"] == "dict"
    with open(run_dir / "updates.csv") as f:
        rows = list(csv.DictReader(f))
    losses = [k for k in rows[-1] if k.startswith("loss")]
    assert losses and all(math.isfinite(float(rows[-1][k])) for k in losses)  # it learned, on finite losses
