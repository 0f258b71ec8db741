"""studies/form_diagnostics.py: what the MAE and HID add to their inputs, and whether λ is pushed."""
from __future__ import annotations

import math

import pytest

from studies import form_diagnostics as form_diagnostics_module


@pytest.fixture
def diagnostics():
    return form_diagnostics_module


def test_diagnostics_read_the_checkpoint_s_own_lambda_and_gate(diagnostics, smoke_run):
    from gcf_train.checkpoint import load_checkpoint

    path = smoke_run / "best.pt"
    found = diagnostics.diagnose(path)
    layer = load_checkpoint(path).model.decoder[0]
    assert found["decoder0_lambda"] == pytest.approx(float(layer.fusion_weight.detach()))
    assert 0.0 < found["decoder0_gate_mean"] < 1.0
    assert found["encoder0_branch_over_token"] > 0.0 and found["encoder1_branch_over_token"] > 0.0


def test_lambda_gradient_is_live(diagnostics, smoke_run):
    found = diagnostics.lambda_gradients(smoke_run / "best.pt")
    assert set(found) == {"decoder0_lambda_grad_spread", "decoder0_lambda_grad_steadiness"}
    assert found["decoder0_lambda_grad_spread"] > 0.0  # lambda is in the graph, batches differ
    assert math.isfinite(found["decoder0_lambda_grad_steadiness"])
