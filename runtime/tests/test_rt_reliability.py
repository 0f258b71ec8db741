"""Issue 17: no traceback, no silent wrong answer, memory bounded by the batch. One section per
defect class; the cases are our own, the classes are the issue's."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest

import gcf_rt.scene as scene_module
from gcf_rt import GcfError, OnlinePredictor, Predictor, read_tracks_csv, table_from_arrays
from gcf_rt.contract import ModelMetadata
from gcf_rt.errors import one_line
from gcf_rt.grid import prediction_time, resample
from gcf_rt.output import PredictionWriter, write_prediction
from gcf_rt.scene import select_neighbors
from gcf_rt.spec import SceneSpec
from gcf_rt.tracks import MAX_TIME_S

from rt_helpers import copy_with_metadata, invoke_cli, model_props, run_cli

HEAD = "t,agent_id,x,y\n"


def _walk(agent: str = "a", n: int = 30, t0: float = 0.0) -> str:
    return "".join(f"{t0 + i / 10:.1f},{agent},{i * 0.1:.2f},{i * 0.05:.2f}\n" for i in range(n))


def _file(tmp_path, text: str | bytes, name: str = "tracks.csv"):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


# --- 1. Overflow in time handling -------------------------------------------------------------
@pytest.mark.parametrize("time", ["1e19", "-4e15", "1.5e12"])
def test_a_far_off_time_is_refused_with_file_line_field(tmp_path, time):
    path = _file(tmp_path, HEAD + _walk() + f"{time},b,1,2\n")
    with pytest.raises(GcfError, match=r"tracks.csv:32: field 't': time .* s is more than 1e\+12"):
        read_tracks_csv(path)
    with pytest.raises(GcfError, match="field 'time'") as err:
        table_from_arrays([0.0, float(time)], ["a", "b"], [[0, 0], [1, 1]])
    assert err.value.line == 2


def test_time_unit_overflow_and_far_prediction_times_are_refused(tmp_path, predictor):
    path = _file(tmp_path, HEAD + _walk(t0=2.0))
    with pytest.raises(GcfError, match="tracks.csv:2: field 't': not a finite number \\(inf\\)"):
        read_tracks_csv(path, time_unit=1e308)
    for at in (1e20, -1e20, MAX_TIME_S * 2, float("nan")):
        with pytest.raises(GcfError, match="must be a finite number within 1e\\+12 s") as err:
            prediction_time(at)
        assert err.value.field == "at"
    done = invoke_cli("predict", path, "--at", "1e20")
    assert done.returncode == 2 and "must be a finite number within 1e+12 s" in done.stderr


# --- 2. Memory that grows with the crowd --------------------------------------------------------
def test_neighbour_selection_in_blocks_equals_one_piece_and_is_bounded(monkeypatch):
    rng = np.random.default_rng(1)
    n = 1500
    obs = rng.uniform(-40, 40, (n, 1, 2)) + np.linspace(0, 1, 8)[None, :, None]
    obs[::7] = obs[3]  # exact distance ties
    spec = SceneSpec()
    monkeypatch.setattr(scene_module, "SELECTION_PAIRS", n * n)
    whole = select_neighbors(obs, obs, np.arange(n), spec)
    monkeypatch.setattr(scene_module, "SELECTION_PAIRS", 1 << 16)
    tracemalloc.start()
    blocked = select_neighbors(obs, obs, np.arange(n), spec)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    np.testing.assert_array_equal(whole[0], blocked[0])
    np.testing.assert_array_equal(whole[1], blocked[1])
    assert peak < 60e6  # one piece: n*n*T_obs*2 float64 = 288 MB per temporary


# --- 3. Memory that grows with the longest id --------------------------------------------------
def test_one_long_id_costs_its_length_once(tmp_path):
    rows = "".join(_walk(f"p{k}", 20, k) for k in range(500))
    path = _file(tmp_path, HEAD + rows + "0.0," + "x" * 20000 + ",1,2\n")
    tracemalloc.start()
    table = read_tracks_csv(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert table.agent.dtype.kind == "i" and len(table.agent_names) == 501
    assert peak < 30e6  # fixed-width per-row ids: 10,001 rows x 80 KB = 800 MB


# --- 4. Whole-file memory: block by block, same output ----------------------------------------
def test_stream_tracks_blocks_equal_predict_tracks(sample_window):
    predictor = Predictor(max_batch=16)
    whole = predictor.predict_tracks(sample_window).prediction
    stream = predictor.stream_tracks(sample_window)
    blocks = list(stream.blocks)
    assert len(blocks) > 1
    steps = [b.step for b in blocks]
    # In step order; blocks share a step only where it has more scenes than a block holds, and
    # then split it by agent.
    assert all(a.max() <= b.min() for a, b in zip(steps, steps[1:]))
    shared = {int(a.max()) for a, b in zip(steps, steps[1:]) if a.max() == b.min()}
    counts = dict(zip(*np.unique(whole.step, return_counts=True)))
    assert all(counts[step] > predictor.block_scenes for step in shared)
    for name in ("trajectories", "probabilities", "mode_indices", "agent", "step"):
        np.testing.assert_array_equal(np.concatenate([getattr(b, name) for b in blocks]),
                                      getattr(whole, name))


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_block_writer_writes_what_the_whole_writer_writes(tmp_path, sample_window, suffix):
    predictor = Predictor(max_batch=16)
    whole = predictor.predict_tracks(sample_window).prediction
    write_prediction(whole, tmp_path / f"whole{suffix}", 0.1)
    with PredictionWriter(tmp_path / f"blocks{suffix}", 0.1, whole.dt) as writer:
        for block in predictor.stream_tracks(sample_window).blocks:
            writer.write(block)
    assert (tmp_path / f"blocks{suffix}").read_bytes() == (tmp_path / f"whole{suffix}").read_bytes()
    if suffix == ".json":
        json.loads((tmp_path / "whole.json").read_text())


# --- 5. Output over input; atomic outputs ------------------------------------------------------
def test_out_or_plot_naming_an_input_is_refused_and_the_input_survives(tmp_path, model_path):
    tracks = _file(tmp_path, HEAD + _walk())
    os.link(tracks, tmp_path / "hard.csv")
    (tmp_path / "soft.csv").symlink_to(tracks)
    before = tracks.read_bytes()
    for out in (tracks, tmp_path / "hard.csv", tmp_path / "soft.csv", tmp_path / "." / tracks.name):
        done = invoke_cli("predict", tracks, "--out", out)
        assert done.returncode == 2 and "writing it would destroy it" in done.stderr, out
    done = invoke_cli("predict", tracks, "--model", model_path, "--plot", model_path)
    assert done.returncode == 2
    assert tracks.read_bytes() == before


def test_a_bad_plot_path_is_refused_before_any_output(tmp_path):
    pytest.importorskip("matplotlib")
    tracks, out = _file(tmp_path, HEAD + _walk()), tmp_path / "out.csv"
    for plot in (tmp_path / "plot.xyz", tmp_path / "missing" / "plot.png"):
        done = invoke_cli("predict", tracks, "--out", out, "--plot", plot)
        assert done.returncode == 2 and not out.exists(), done.stderr


def test_a_failure_mid_run_leaves_no_half_file(tmp_path, monkeypatch, sample_window_csv):
    out = tmp_path / "out.csv"
    out.write_text("the previous result\n")
    calls = []

    def failing(self, prediction):
        calls.append(1)
        if len(calls) == 2:
            raise GcfError("simulated failure")
        return original(self, prediction)

    original = PredictionWriter.write
    monkeypatch.setattr(PredictionWriter, "write", failing)
    monkeypatch.setattr("gcf_rt.predictor.DEFAULT_MAX_BATCH", 8)
    done = invoke_cli("predict", sample_window_csv, "--out", out)
    assert done.returncode == 2 and len(calls) == 2
    assert out.read_text() == "the previous result\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]  # no temporary left


# --- 6. Write errors ----------------------------------------------------------------------------
def test_a_full_disk_on_stdout_is_one_line_and_non_zero(sample_window_csv):
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "gcf_rt.cli", "predict", sample_window_csv],
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip() == "gcf-rt: error: <stdout>: cannot write: No space left on device"


def test_a_closed_pipe_ends_quietly(sample_window_csv):
    done = subprocess.run(f"'{sys.executable}' -m gcf_rt.cli predict '{sample_window_csv}' | head -c 10",
                          shell=True, capture_output=True, text=True, timeout=120,
                          executable="/bin/bash")
    assert done.stdout == "agent_id,t" and done.stderr == ""


# --- 7. The model contract, checked at load ----------------------------------------------------
@pytest.mark.parametrize("key, value, message", [
    ("dt", '"0.4"', "'gcf.dt' is not JSON a number"), ("dt", "Infinity", "invalid scene spec"),
    ("top_k", "0", "top_k=0 must be"), ("top_k", "-1", "'gcf.top_k' is out of range"),
    ("top_k", "2.5", "'gcf.top_k' is not JSON an integer"), ("k_modes", "0", "k_modes=0"),
    ("with_attention", '"no"', "not JSON true or false"),
    ("schema_version", '"1"', "'gcf.schema_version' is not JSON an integer"),
    ("t_pred", "1000000000", "'gcf.t_pred' is out of range"),
    ("n_max", "100000", "'gcf.n_max' is out of range"),
    ("temperature", "0", "temperature=0.0 must be a positive finite number"),
    ("temperature", "-1e-3", "temperature=-0.001 must be"), ("temperature", "NaN", "=nan must"),
    ("temperature", "Infinity", "temperature=inf must"),
    ("temperature", '"1.0"', "'gcf.temperature' is not JSON a number"),
    ("agent_type", "1", "'gcf.agent_type' is not JSON a string"),
])
def test_metadata_of_the_wrong_type_or_size_is_refused(model_path, key, value, message):
    props = {**model_props(model_path), f"gcf.{key}": value}
    with pytest.raises(GcfError, match=message):
        ModelMetadata.from_props(props, "m.onnx")


@pytest.mark.parametrize("key, value, message", [
    ("t_pred", "13", "output trajectories is float32 .*; the gcf contract needs float32 "
                     r"\[\?, \?, 13, 2\]"),
    ("top_k", "20", None),
])
def test_graph_outputs_that_contradict_the_metadata_are_refused(model_path, tmp_path, key, value,
                                                                message):
    props = {**model_props(model_path), f"gcf.{key}": value}
    path = copy_with_metadata(model_path, tmp_path / "m.onnx", props)
    if message is None:
        Predictor(path)
        return
    with pytest.raises(GcfError, match=message) as err:
        Predictor(path)
    assert err.value.path == str(path)


def _outputs_edited(predictor, monkeypatch, edit) -> None:
    """Make ``predictor``'s session return ``edit(outputs)`` instead of its outputs."""
    session = predictor._session

    class Edited:
        def __getattr__(self, name):
            return getattr(session, name)

        def run(self, names, feed, run_options=None):
            return edit(session.run(names, feed, run_options))

    monkeypatch.setattr(predictor, "_session", Edited())


def test_fewer_returned_scenes_are_never_broadcast(predictor, sample_window, monkeypatch):
    assert len(predictor.predict_tracks(sample_window).prediction) > 1
    _outputs_edited(predictor, monkeypatch, lambda outputs: [out[:1] for out in outputs])
    with pytest.raises(GcfError, match="model output trajectories is .* for .* scenes"):
        predictor.predict_tracks(sample_window)


# --- 8. Non-finite or non-normalised probabilities --------------------------------------------
@pytest.mark.parametrize("scale", [0.0, -1.0, 3.0])
def test_probabilities_that_are_no_distribution_are_refused(predictor, sample_window, monkeypatch,
                                                            scale):
    _outputs_edited(predictor, monkeypatch,
                    lambda outputs: [outputs[0], outputs[1] * scale, *outputs[2:]])
    with pytest.raises(GcfError, match="model probabilities are not a distribution .* for agent"):
        predictor.predict_tracks(sample_window)


# --- 9. int8 is never a default ------------------------------------------------------------------
def test_int8_is_not_a_default(predictor):
    assert predictor.metadata.precision == "fp32"
    import inspect

    gcf_export = pytest.importorskip("gcf_export.cli")
    assert inspect.signature(gcf_export.export_command).parameters["quantize"].default.default \
        is None


# --- 10. One parsing rule per case, as the C++ reader has them ---------------------------------
@pytest.mark.parametrize("cell", ["１２", "\u00a01.5", "1.5\u2028", "\u30001", "٣", "1\x1c"])
def test_numbers_are_ascii(tmp_path, cell):
    with pytest.raises(GcfError, match="tracks.csv:3: field 'x': not a number"):
        read_tracks_csv(_file(tmp_path, HEAD + "0,a,1,2\n" + f"0.1,a,{cell},2\n"))


def test_ids_keep_unicode_whitespace_and_separators(tmp_path):
    ids = ["a", "a\u00a0", "\u00a0a", "p\u2028q", "p\u0085q", "b\u3000"]
    text = HEAD + "".join(f'0,"{name}",1,2\n' for name in ids)
    table = read_tracks_csv(_file(tmp_path, text))
    assert sorted(table.agent_names.tolist()) == sorted(ids) and len(table) == len(ids)


def test_lines_end_at_lf_crlf_or_cr_only_and_quotes_never_span_lines(tmp_path):
    text = "t,agent_id,x,y\r0,a,1,2\r\n0.1,a,1,2\n0.2,a\u2028b,1,2\r"
    table = read_tracks_csv(_file(tmp_path, text))
    assert table.line.tolist() == [2, 3, 4] and "a\u2028b" in table.agent_names
    with pytest.raises(GcfError, match="tracks.csv:2: expected 4 fields, found 2"):
        read_tracks_csv(_file(tmp_path, HEAD + '0,"a\nb",1,2\n'))


@pytest.mark.parametrize("bad", [b"\xc0\x80", b"\xed\xa0\x80", b"\xf4\x90\x80\x80", b"\xff"])
def test_strict_utf8_names_the_byte(tmp_path, bad):
    data = HEAD.encode() + b"0,a" + bad + b",1,2\n"
    with pytest.raises(GcfError, match=f"not UTF-8 text \\(byte {len(HEAD) + 3}\\)"):
        read_tracks_csv(_file(tmp_path, data))


def test_the_first_bad_row_in_file_order_is_refused(tmp_path):
    text = HEAD + "0,a,1,2\n0.1,,1,2\n0.2,a,x,2\n0.3,a,1\n"
    with pytest.raises(GcfError, match="tracks.csv:3: field 'agent_id': empty agent id"):
        read_tracks_csv(_file(tmp_path, text))


# --- 11. Option values that mean nothing -------------------------------------------------------
@pytest.mark.parametrize("dt_in", [0.0, -1.0, float("nan"), float("-inf"), float("inf")])
def test_meaningless_dt_in_is_refused(tmp_path, dt_in):
    table = read_tracks_csv(_file(tmp_path, HEAD + _walk()))
    with pytest.raises(GcfError, match="positive number of seconds") as err:
        resample(table, 0.4, dt_in=dt_in)
    assert err.value.field == "dt_in"


def test_a_tiny_dt_in_does_not_hide_coarse_input(tmp_path):
    table = read_tracks_csv(_file(tmp_path, HEAD + _walk()), time_unit=10)
    with pytest.raises(GcfError, match="sampled every 1 s, coarser"):
        resample(table, 0.4, dt_in=1e-9)


# --- 12. Every refusal is one line --------------------------------------------------------------
def test_numpy_warnings_and_onnxruntime_logs_stay_off_stderr(tmp_path, model_path):
    far = _file(tmp_path, HEAD + "".join(f"{i / 10},a,{(i - 20) * 1e307},1e308\n"
                                         for i in range(41)))
    broken = _file(tmp_path, model_path.read_bytes()[:5000], "broken.onnx")
    for args in ([far], [far, "--model", broken]):
        done = run_cli("predict", *args)
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert "Warning" not in done.stderr and "[E:" not in done.stderr


def test_messages_are_printable_ascii(tmp_path):
    assert one_line("a\x0bb\u2028c\u00f1\t") == "a\\x0bb\\u2028c\\xf1\\t"
    path = _file(tmp_path, HEAD + "0,a\x1cb,1,2\n0.1,a\x1cb,1,x\n")
    with pytest.raises(GcfError) as err:
        read_tracks_csv(path)
    assert str(err.value).isascii() and str(err.value).isprintable()


# --- 13. API edges ------------------------------------------------------------------------------
def test_thread_counts_beyond_the_cores_are_refused(model_path):
    for threads in (10000, 0, 2.5, True):
        with pytest.raises(GcfError, match="threads must be between 1 and the"):
            Predictor(model_path, threads=threads)


@pytest.mark.parametrize("top_k", [0, 99, 2.5, "3", True])
def test_bad_top_k_is_a_gcf_error_at_construction_and_call(predictor, sample_window, top_k):
    with pytest.raises(GcfError, match="top_k must be between 1 and the model's"):
        OnlinePredictor(predictor, top_k=top_k)
    with pytest.raises(GcfError, match="top_k must be between 1 and the model's"):
        predictor.predict_tracks(sample_window, top_k=top_k)
