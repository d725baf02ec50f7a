"""unified.fast.ppo_loss.FastClipPPOLoss against TorchRL's ClipPPOLoss, on networks built by unified's own builders
(stock modules, fast=False) as unified's PPO builds its loss: the same outputs and gradients on a minibatch of a
collected batch after GAE, the same parameters after a few Adam steps from the same seed, and `takes` refusing
what the fast forward does not reproduce."""

from __future__ import annotations

import copy
import importlib
from unittest import mock

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded, Categorical
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import IndependentNormal, NormalParamExtractor, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from unified.algorithms.base import clip_and_step, make_adam
from unified.algorithms.ppo import PPO, PPOConfig
from unified.fast.internals import INTERNALS
from unified.fast.ppo_loss import FastClipPPOLoss
from unified.networks import build_network
from unified.networks.heads import make_actor, make_shared_actor_critic
from unified.networks.lstm import LSTMConfig
from unified.networks.mlp import MLPConfig

OBS = (4,)
ACTIONS = {
    "categorical": Categorical(2),
    "tanh_normal": Bounded(-1.0, 1.0, shape=(6,)),
    "tanh_normal_bounds": Bounded(low=torch.tensor([-2.0, 0.0, -0.5]), high=torch.tensor([2.0, 3.0, 0.5]), shape=(3,)),
}
MINIBATCHES = 4


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Single-threaded torch, as unified's runs (threads=1): these small tensors gain nothing from more, and on a busy
    machine the thread pool's waits dominate."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def networks(action: str, shared: bool, network_cfg=None):
    """(actor, GAE's critic, the loss's critic) as unified's PPO builds them, with TorchRL's own modules."""
    network_cfg = network_cfg or MLPConfig()
    spec = ACTIONS[action]
    if shared:  # the loss's critic is the critic's head, reading the trunk the actor's pass wrote
        return make_shared_actor_critic(network_cfg, OBS, spec, torch.device("cpu"))
    actor = make_actor(network_cfg, OBS, spec)
    critic = build_network(network_cfg, OBS, 1, "state_value")
    return actor, critic, critic


def ppo_loss(actor, critic, entropy_coeff: float = 0.01, normalize: bool = True, **changes) -> ClipPPOLoss:
    """ClipPPOLoss with unified.algorithms.ppo's arguments (and `changes`)."""
    kwargs = dict(
        clip_epsilon=0.2,
        entropy_bonus=entropy_coeff > 0,
        entropy_coeff=entropy_coeff,
        critic_coeff=0.5,
        normalize_advantage=normalize,
        loss_critic_type="l2",
        functional=False,
        log_explained_variance=False,
    )
    return ClipPPOLoss(actor, critic, **{**kwargs, **changes})


def collected(actor, critic, envs: int = 4, steps: int = 32) -> TensorDict:
    """[envs, steps] steps of the actor's exploring actions (episodes ending at random), then GAE's advantage and
    value target as PPO.update computes them."""
    observations = torch.randn(envs, steps + 1, *OBS)
    batch = TensorDict({"observation": observations[:, :-1]}, [envs, steps])
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        actor(batch)
    done = torch.rand(envs, steps, 1) < 0.1
    batch["next"] = TensorDict(
        {
            "observation": observations[:, 1:],
            "reward": torch.randn(envs, steps, 1),
            "done": done,
            "terminated": done & (torch.rand(envs, steps, 1) < 0.5),
        },
        [envs, steps],
    )
    with torch.no_grad():
        GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=False)(batch)
    return batch


def minibatches(batch: TensorDict):
    """PPO._minibatches for a feed-forward network: random chunks of the flattened batch."""
    flat = batch.reshape(-1)
    for idx in torch.randperm(flat.shape[0]).chunk(MINIBATCHES):
        yield flat[idx]


def stock_and_fast(action: str, shared: bool, seed: int = 0, **loss_kwargs):
    """A stock loss whose policy moved away from the one that collected the batch (ratios clip), a deep copy of it
    adopted by FastClipPPOLoss, and the batch."""
    torch.manual_seed(seed)
    actor, critic, loss_critic = networks(action, shared)
    stock = ppo_loss(actor, loss_critic, **loss_kwargs)
    batch = collected(actor, critic)
    with torch.no_grad():
        for p in stock.parameters():
            p.add_(torch.randn_like(p) * 0.15)
    fast = copy.deepcopy(stock)
    assert FastClipPPOLoss.takes(fast)
    FastClipPPOLoss.adopt(fast)
    return stock, fast, batch


def fast_path_only():
    """While active, a fall back to ClipPPOLoss.forward fails: what runs is FastClipPPOLoss's own forward."""
    return mock.patch.object(ClipPPOLoss, "forward", side_effect=AssertionError("the stock forward ran"))


def total_loss(out: TensorDict) -> torch.Tensor:
    """What PPO.update steps on."""
    return out["loss_objective"] + out.get("loss_critic", torch.zeros(())) + out.get("loss_entropy", torch.zeros(()))


def assert_same_outputs(stock_out: TensorDict, fast_out: TensorDict) -> None:
    assert set(fast_out.keys()) == set(stock_out.keys())
    for key in stock_out.keys():
        torch.testing.assert_close(
            fast_out[key], stock_out[key], rtol=1e-6, atol=1e-7, msg=lambda m, key=key: f"{key}: {m}"
        )


def assert_same_tensors(stock_tensors, fast_tensors, what: str) -> None:
    stock_tensors, fast_tensors = list(stock_tensors), list(fast_tensors)
    assert len(stock_tensors) == len(fast_tensors)
    for i, (a, b) in enumerate(zip(stock_tensors, fast_tensors)):
        if a is None:  # a gradient neither loss reaches (no critic loss)
            assert b is None, f"{what} {i}"
            continue
        scale = float(a.detach().abs().max()) + 1e-12  # relative to the tensor's largest entry
        torch.testing.assert_close(b, a, rtol=1e-6, atol=1e-6 * scale, msg=lambda m, i=i: f"{what} {i}: {m}")


def assert_same_gradients(stock, fast) -> None:
    assert_same_tensors(
        [p.grad for p in stock.parameters()], [p.grad for p in fast.parameters()], "gradient of parameter"
    )


def compare_one_minibatch(stock, fast, minibatch) -> TensorDict:
    torch.manual_seed(1)  # TanhNormal's Monte Carlo entropy draws
    stock_out = stock(minibatch)
    torch.manual_seed(1)
    with fast_path_only():
        fast_out = fast(minibatch)
    assert_same_outputs(stock_out, fast_out)
    total_loss(stock_out).backward()
    total_loss(fast_out).backward()
    assert any(float(p.grad.abs().max()) > 0 for p in stock.parameters() if p.grad is not None)
    assert_same_gradients(stock, fast)
    return stock_out


def train(loss, batch, epochs: int = 2) -> None:
    """PPO.update's gradient steps (Adam, gradient-norm clipping) over `epochs` passes of minibatches."""
    optimizer, params = make_adam(loss.parameters(), 3e-4), list(loss.parameters())
    torch.manual_seed(2)
    for _ in range(epochs):
        for minibatch in minibatches(batch):
            clip_and_step(total_loss(loss(minibatch)), params, optimizer, 0.5)


@pytest.mark.parametrize("normalize", [True, False], ids=["normalized", "raw_advantage"])
@pytest.mark.parametrize("entropy_coeff", [0.0, 0.01], ids=["no_entropy", "entropy"])
@pytest.mark.parametrize("shared", [False, True], ids=["separate", "shared"])
@pytest.mark.parametrize("action", list(ACTIONS))
def test_fast_loss_matches_stock_outputs_gradients_and_training(action, shared, entropy_coeff, normalize):
    stock, fast, batch = stock_and_fast(action, shared, entropy_coeff=entropy_coeff, normalize=normalize)
    torch.manual_seed(3)
    minibatch = next(minibatches(batch))
    out = compare_one_minibatch(stock, fast, minibatch)
    expected = {"loss_objective", "loss_critic", "clip_fraction", "kl_approx", "ESS", "max_ratio", "mean_ratio"}
    assert set(out.keys()) == expected | ({"entropy", "loss_entropy"} if entropy_coeff else set())
    assert 0 < float(out["clip_fraction"]) < 1  # both branches of the clipped objective are taken
    train(stock, batch)
    with fast_path_only():
        train(fast, batch)
    assert_same_tensors(stock.parameters(), fast.parameters(), "parameter after training")


@pytest.mark.parametrize(
    "changes",
    [
        dict(clip_epsilon=(0.1, 0.3)),  # asymmetric clipping
        dict(loss_critic_type="smooth_l1", log_explained_variance=True),
        dict(samples_mc_entropy=3),
        dict(critic_coeff=0.0),  # no critic loss
    ],
    ids=["asymmetric_clip", "smooth_l1_explained_variance", "three_entropy_samples", "no_critic"],
)
def test_fast_loss_matches_stock_in_other_configurations(changes):
    stock, fast, batch = stock_and_fast("tanh_normal_bounds", True, **changes)
    torch.manual_seed(3)
    compare_one_minibatch(stock, fast, next(minibatches(batch)))


@pytest.mark.parametrize("shared", [False, True], ids=["separate", "shared"])
@pytest.mark.parametrize("action", ["categorical", "tanh_normal_bounds"])
def test_ppo_update_with_the_adopted_loss_matches_stock(action, shared):
    cfg = PPOConfig(steps_per_batch=16, epochs=2, minibatches=4, entropy_coeff=0.01, shared_network=shared)
    torch.manual_seed(0)
    stock = PPO(cfg, MLPConfig(), OBS, ACTIONS[action], torch.device("cpu"))
    batch = collected(stock.actor, stock.critic, envs=2, steps=16).exclude("advantage", "value_target")
    fast = copy.deepcopy(stock)  # its optimiser holds the copy's parameters
    FastClipPPOLoss.adopt(fast.loss)
    logs = []
    torch.manual_seed(1)
    logs.append(stock.update(batch.clone()))
    torch.manual_seed(1)
    with fast_path_only():
        logs.append(fast.update(batch.clone()))
    assert logs[1].keys() == logs[0].keys()
    for key in logs[0]:
        assert logs[1][key] == pytest.approx(logs[0][key], rel=1e-6, abs=1e-7), key
    assert_same_tensors(stock.loss.parameters(), fast.loss.parameters(), "parameter after PPO.update")


@pytest.mark.parametrize("action", ["categorical", "tanh_normal_bounds"])
def test_without_diagnostics_the_loss_terms_and_gradients_are_stock_ones(action):
    stock, fast, batch = stock_and_fast(action, False)
    fast.diagnostics = False
    torch.manual_seed(3)
    minibatch = next(minibatches(batch))
    torch.manual_seed(1)
    stock_out = stock(minibatch)
    torch.manual_seed(1)
    with fast_path_only():
        fast_out = fast(minibatch)
    assert set(fast_out.keys()) == {"loss_objective", "loss_critic", "loss_entropy", "entropy"}
    assert_same_outputs(stock_out.select(*fast_out.keys()), fast_out)
    total_loss(stock_out).backward()
    total_loss(fast_out).backward()
    assert_same_gradients(stock, fast)
    assert "diagnostics" not in str(list(fast.state_dict()))


def test_adopt_keeps_parameters_state_dict_and_deep_copies():
    stock, fast, batch = stock_and_fast("tanh_normal", True)
    adopted = copy.deepcopy(stock)
    params_before, keys_before = list(adopted.parameters()), list(adopted.state_dict())
    optimizer = make_adam(adopted.parameters(), 3e-4)  # built before adopt: must stay valid
    FastClipPPOLoss.adopt(adopted)
    assert type(adopted) is FastClipPPOLoss and FastClipPPOLoss.takes(adopted)
    params_after = list(adopted.parameters())
    assert len(params_after) == len(params_before) and all(a is b for a, b in zip(params_after, params_before))
    assert list(adopted.state_dict()) == keys_before
    adopted.load_state_dict(stock.state_dict())
    # a deep copy holds its own modules: training it leaves the original alone and still matches stock
    twin = copy.deepcopy(fast)
    twin_modules = {id(leaf.module) for leaf in twin._fast_plan["actor"]}
    assert twin_modules.isdisjoint(id(leaf.module) for leaf in fast._fast_plan["actor"])
    assert twin_modules <= {id(m) for m in twin.modules()}
    train(twin, batch)
    train(stock, batch)
    assert_same_tensors(stock.parameters(), twin.parameters(), "parameter of the deep copy after training")
    before = [p.detach().clone() for p in adopted.parameters()]
    clip_and_step(total_loss(adopted(next(minibatches(batch)))), list(adopted.parameters()), optimizer, 0.5)
    assert any(not torch.equal(a, b) for a, b in zip(before, adopted.parameters()))


def test_minibatch_keys_select_what_forward_reads():
    stock, fast, batch = stock_and_fast("categorical", True)
    keys = fast.minibatch_keys()
    assert {"observation", "action", "action_log_prob", "advantage", "value_target"} <= set(keys)
    assert "trunk" not in keys and "logits" not in keys  # written by the modules themselves
    torch.manual_seed(3)
    full = next(minibatches(batch))
    torch.manual_seed(3)
    selected = next(minibatches(batch.select(*keys, strict=False)))
    assert len(list(selected.keys(True, True))) < len(list(full.keys(True, True)))
    stock_out = stock(full)
    with fast_path_only():
        fast_out = fast(selected)
    assert_same_outputs(stock_out, fast_out)
    total_loss(stock_out).backward()
    total_loss(fast_out).backward()
    assert_same_gradients(stock, fast)


def test_minibatches_it_does_not_cover_go_to_the_stock_forward():
    stock, fast, batch = stock_and_fast("categorical", False)
    torch.manual_seed(3)
    minibatch = next(minibatches(batch))
    masked = minibatch.clone()
    masked["shifted_valid"] = torch.rand(minibatch.shape) < 0.7  # a masked reduction and normalisation
    assert_same_outputs(stock(masked), fast(masked))
    without_advantage = minibatch.exclude("advantage", "value_target")  # stock runs its value estimator
    assert_same_outputs(stock(without_advantage.clone()), fast(without_advantage.clone()))
    # tensordict's dispatch: inputs as keywords ("next_reward" for ("next", "reward")), along [envs, time]
    inputs = {"_".join(key) if isinstance(key, tuple) else key: batch.get(key) for key in stock.in_keys}
    for stock_value, fast_value in zip(stock(**inputs), fast(**inputs)):
        torch.testing.assert_close(fast_value, stock_value, rtol=1e-6, atol=1e-7)


def test_takes_refuses_what_the_fast_forward_does_not_reproduce():
    lstm = LSTMConfig(hidden=[32], hidden_size=16)
    for shared in (False, True):
        actor, _, loss_critic = networks("categorical", shared, lstm)
        assert not FastClipPPOLoss.takes(ppo_loss(actor, loss_critic))
    actor, critic, _ = networks("tanh_normal", False)
    assert FastClipPPOLoss.takes(ppo_loss(actor, critic))
    for changes in (
        dict(functional=True),
        dict(clip_value=0.2),
        dict(separate_losses=True),
        dict(reduction="sum"),
        dict(entropy_coeff=0.01, samples_mc_entropy=0),
    ):
        assert not FastClipPPOLoss.takes(ppo_loss(actor, critic, **changes)), changes
    # a part that is not an nn.Module in a TensorDictModule, and a distribution other than Categorical / TanhNormal
    lambda_critic = TensorDictModule(
        lambda obs: obs.sum(-1, keepdim=True), in_keys=["observation"], out_keys=["state_value"]
    )
    assert not FastClipPPOLoss.takes(ppo_loss(actor, lambda_critic))
    normal_actor = ProbabilisticActor(
        TensorDictModule(
            torch.nn.Sequential(torch.nn.Linear(4, 12), NormalParamExtractor()),
            in_keys=["observation"],
            out_keys=["loc", "scale"],
        ),
        in_keys=["loc", "scale"],
        distribution_class=IndependentNormal,
        return_log_prob=True,
    )
    assert not FastClipPPOLoss.takes(ppo_loss(normal_actor, critic))
    refused = ppo_loss(normal_actor, critic)
    with pytest.raises(ValueError, match="takes"):
        FastClipPPOLoss.adopt(refused)
    assert type(refused) is ClipPPOLoss


def test_internals_listed_exist_in_the_installed_versions():
    actor, critic, _ = networks("categorical", False)
    instances = {"PPOLoss": ppo_loss(actor, critic), "TensorDictModule": critic}
    for entry in (e for e in INTERNALS if "unified/fast/ppo_loss.py" in e.used_in):
        module_path, owner = entry.owner.rsplit(".", 1)
        cls = getattr(importlib.import_module(module_path), owner)
        instance = instances[owner]
        assert isinstance(instance, cls) and entry.name in vars(instance), entry
