"""The native batched CartPole against gymnasium's CartPole-v1, and the thesis's seed protocol."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from unified.envs.cartpole import CartPoleEnv


@pytest.mark.parametrize("num_envs", [1, 5])
def test_check_env_specs(num_envs):
    check_env_specs(CartPoleEnv(num_envs), seed=0)


def test_dynamics_match_gymnasium_step_by_step():
    """From gymnasium's own states, one step of ours gives gymnasium's next state and ending."""
    gym_env = gymnasium.make("CartPole-v1").unwrapped
    ours = CartPoleEnv(1, max_steps=None)
    ours.reset()
    rng = np.random.default_rng(0)
    checked_endings = 0
    for episode in range(20):
        gym_env.reset(seed=episode)
        for _ in range(500):
            state = np.array(gym_env.state, dtype=np.float64)
            action = int(rng.integers(2))
            gym_obs, gym_reward, gym_terminated, _, _ = gym_env.step(action)
            ours.state = torch.tensor(state, dtype=torch.float32).unsqueeze(0)
            out = ours.step(TensorDict({"action": torch.tensor([action])}, batch_size=[1]))["next"]
            np.testing.assert_allclose(out["observation"][0].numpy(), gym_obs, rtol=1e-5, atol=1e-5)
            assert float(out["reward"]) == gym_reward
            assert bool(out["terminated"]) == gym_terminated
            if gym_terminated:
                checked_endings += 1
                break
    assert checked_endings == 20  # random actions end every episode: the termination rule is covered


def test_v1_truncates_at_500_and_seed_protocol_scores_750_per_perfect_window():
    env = CartPoleEnv(2, max_steps=500)
    env.set_seed(0)
    td = env.reset()
    for step in range(1, 501):
        env.state = torch.zeros(2, 4)  # hold the pole upright: only the time limit can end it
        td = env.step(td.set("action", torch.tensor([0, 1])))["next"]
        if step < 500:
            assert not td["done"].any()
    assert td["truncated"].all() and not td["terminated"].any()

    # thesis protocol: 200-step episodes, +1 per step, -50 on the last: 5 episodes per 1000 steps
    env = CartPoleEnv(1, max_steps=200, end_penalty=-50.0)
    env.set_seed(0)
    td, total = env.reset(), 0.0
    for _ in range(1000):
        env.state = torch.zeros(1, 4)
        td = env.step(td.set("action", torch.tensor([0])))
        total += float(td["next", "reward"])
        td = env.step_mdp(td) if not td["next", "done"].any() else env.reset()
    assert total == 750.0


def test_same_seed_same_start_different_seed_differs():
    def start(seed):
        env = CartPoleEnv(4)
        env.set_seed(seed)
        return env.reset()["observation"]

    assert torch.equal(start(3), start(3))
    assert not torch.equal(start(3), start(4))
