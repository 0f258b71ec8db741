"""gcf_train.layers.dropout: nn.Dropout's function with cheaper CPU masks."""
from __future__ import annotations

import pytest
import torch

from gcf_train.layers.dropout import Dropout, uniform_int16


def test_uniform_int16_covers_the_range_evenly_in_every_lane():
    torch.manual_seed(0)
    values = uniform_int16(torch.Size([400_000, 4])).to(torch.int32)
    assert values.min() == -32768 and values.max() == 32767
    # each of the four 16-bit lanes of a 64-bit draw, including its sign lane, is fair
    for lane in values.T:
        assert abs(float((lane < 0).float().mean()) - 0.5) < 0.005
        assert abs(float((lane & 1).float().mean()) - 0.5) < 0.005
    assert uniform_int16(torch.Size([3, 5])).shape == (3, 5)  # numel not a multiple of four


def test_rate_scale_and_mean_match_nn_dropout():
    torch.manual_seed(0)
    layer = Dropout(0.1).train()
    x = torch.full((1000, 1000), 2.0)
    y = layer(x)
    dropped = float((y == 0).float().mean())
    assert abs(dropped - 0.1) < 4 * (0.1 * 0.9 / x.numel()) ** 0.5
    kept = y[y != 0]
    assert torch.allclose(kept, torch.tensor(2.0 / (1 - 6554 / 65536)))  # p rounded to 2^-16
    assert abs(float(y.mean()) - 2.0) < 0.01


def test_gradient_flows_through_kept_elements_only():
    torch.manual_seed(1)
    x = torch.randn(64, 128, requires_grad=True)
    y = Dropout(0.3).train()(x)
    y.sum().backward()
    kept = y.detach() != 0
    assert torch.all(x.grad[~kept] == 0)
    assert torch.allclose(x.grad[kept], torch.tensor(Dropout(0.3).scale))


def test_masks_follow_torch_seed():
    layer = Dropout(0.5).train()
    x = torch.ones(1000)
    torch.manual_seed(7)
    first = layer(x)
    torch.manual_seed(7)
    assert torch.equal(layer(x), first)
    assert not torch.equal(layer(x), first)


def test_identity_in_eval_or_at_zero_and_refuses_bad_rates():
    x = torch.randn(4, 4)
    assert Dropout(0.5).eval()(x) is x
    assert Dropout(0.0).train()(x) is x
    assert Dropout(0.5).train()(x.to(torch.bfloat16)).dtype == torch.bfloat16
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="dropout probability"):
            Dropout(bad)
