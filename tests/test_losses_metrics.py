"""Losses and metrics against hand-computed values."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gcf_train.losses.soft_label import SoftLabelCrossEntropy, mode_distances
from gcf_train.metrics import BrierMinFDE, CVaR, MinADE, MinFDE, MissRate

# One scene, two modes, two steps. Truth moves 1 m/step along x.
TRUTH = np.array([[[1.0, 0.0], [2.0, 0.0]]])
PRED = np.array([[[[1.0, 1.0], [2.0, 1.0]],      # 1 m off at both steps
                  [[1.0, 0.0], [2.0, 3.0]]]])    # exact, then 3 m off
PROB = np.array([[0.25, 0.75]])


def test_min_ade_min_fde_hand_values():
    ade, fde = MinADE(), MinFDE()
    ade.update(PRED, PROB, TRUTH)
    fde.update(PRED, PROB, TRUTH)
    assert ade.compute() == pytest.approx(1.0)  # mode 0: (1+1)/2; mode 1: (0+3)/2
    assert fde.compute() == pytest.approx(1.0)


def test_miss_rate_brier_and_cvar_accumulate_over_batches():
    mr = MissRate(0.5)
    brier = BrierMinFDE()
    for _ in range(2):
        mr.update(PRED, PROB, TRUTH)
        brier.update(PRED, PROB, TRUTH)
    assert mr.compute() == 1.0
    assert brier.compute() == pytest.approx(1.0 + 0.75 ** 2)  # best final is mode 0, p=0.25
    cvar = CVaR(0.2)
    errors = np.arange(1.0, 11.0)  # minFDE 1..10: the worst 20 % are 9 and 10
    preds = np.zeros((10, 1, 2, 2))
    preds[:, 0, -1, 0] = errors
    cvar.update(preds, np.ones((10, 1)), np.zeros((10, 2, 2)))
    assert cvar.compute() == pytest.approx(9.5)


def test_empty_metric_is_nan_not_zero():
    assert math.isnan(MinADE().compute())


@pytest.mark.parametrize("distance, power", [("norm", 1), ("squared", 2)])
def test_soft_label_cross_entropy(distance, power):
    future = torch.zeros(1, 2, 2)
    modes = torch.tensor([[[0.0, 0.0], [0.0, 0.0]], [[3.0, 0.0], [0.0, 4.0]]])
    d = mode_distances(future, modes)
    torch.testing.assert_close(d, torch.tensor([[0.0, 5.0]]))
    scores = torch.tensor([[0.3, -0.2]])
    labels = torch.softmax(-torch.tensor([0.0, 5.0 ** power]), 0)
    expected = -(labels * torch.log_softmax(scores[0], 0)).sum()
    torch.testing.assert_close(SoftLabelCrossEntropy(distance)(scores, d), expected)


def test_soft_label_rejects_unknown_distance():
    with pytest.raises(ValueError):
        SoftLabelCrossEntropy("l1")
