"""The arena choice of `Predictor`: each setting reaches onnxruntime and changes no prediction."""
from __future__ import annotations

import numpy as np
import pytest

from gcf_rt import Predictor
from gcf_rt.errors import GcfError
from gcf_rt.session import DEFAULT_ARENA, Arena, run_options, session_options

SHRINK_KEY = "memory.enable_memory_arena_shrinkage"


def test_each_setting_reaches_the_session_and_run_options():
    assert session_options(arena="on").enable_cpu_mem_arena
    assert not session_options(arena=Arena.OFF).enable_cpu_mem_arena
    assert session_options(arena="shrink").enable_cpu_mem_arena
    assert run_options("shrink").get_run_config_entry(SHRINK_KEY) == "cpu:0"
    for arena in ("on", "off"):
        with pytest.raises(RuntimeError):  # onnxruntime: no such entry
            run_options(arena).get_run_config_entry(SHRINK_KEY)
    assert DEFAULT_ARENA is Arena.ON


@pytest.mark.parametrize("arena", ["off", "shrink"])
def test_arena_setting_changes_no_prediction(model_path, predictor, sample_window, arena):
    other = Predictor(model_path, arena=arena)
    a = predictor.predict_tracks(sample_window).prediction
    for _ in range(2):  # the second run starts from a shrunk arena
        b = other.predict_tracks(sample_window).prediction
        np.testing.assert_array_equal(a.trajectories, b.trajectories)
        np.testing.assert_array_equal(a.probabilities, b.probabilities)


def test_unknown_arena_is_a_one_line_refusal(model_path):
    with pytest.raises(GcfError, match=r"^arena must be one of on, off, shrink, got 'big'$"):
        Predictor(model_path, arena="big")
