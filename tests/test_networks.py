"""Network pieces written by hand, checked against the TorchRL modules they stand in for."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.modules import LSTMModule

from unified.networks.lstm import StepLSTMModule

KEYS = dict(in_keys=["x", "h", "c"], out_keys=["y", ("next", "h"), ("next", "c")])


@pytest.mark.parametrize("layers", [1, 2])
@pytest.mark.parametrize("shape", [[3], [2, 3], []])
def test_step_lstm_module_steps_as_torchrl_lstm_module(layers, shape):
    """One step (collection): the same outputs and next states, episode starts (is_init) zeroing
    the stored states, and zero states when the tensordict has none yet."""
    torch.manual_seed(0)
    fast = StepLSTMModule(input_size=5, hidden_size=7, num_layers=layers, **KEYS)
    reference = LSTMModule(input_size=5, hidden_size=7, num_layers=layers, **KEYS)
    reference.load_state_dict(fast.state_dict())
    td = TensorDict({"x": torch.randn(*shape, 5), "h": torch.randn(*shape, layers, 7), "c": torch.randn(*shape, layers, 7),
                     "is_init": torch.rand(*shape, 1) < 0.5}, batch_size=shape)
    for inputs in (td, td.exclude("h", "c")):
        ours, theirs = fast(inputs.clone()), reference(inputs.clone())
        for key in KEYS["out_keys"]:
            assert ours[key].shape == theirs[key].shape
            torch.testing.assert_close(ours[key], theirs[key])
    if td["is_init"].any():  # a fresh episode's step ignores the state stored before it
        fresh = td["is_init"].squeeze(-1)
        zeroed = td.clone()
        zeroed["h"][fresh] = 0.0
        zeroed["c"][fresh] = 0.0
        torch.testing.assert_close(fast(td.clone())["y"], fast(zeroed)["y"])
