"""Hostile track tables: the runtime either predicts finite numbers or raises GcfError."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcf_rt import GcfError, read_tracks_csv, table_from_arrays

from rt_strategies import track_tables


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tracks=track_tables(), at_step=st.one_of(st.none(), st.integers(-10, 60)),
       top_k=st.one_of(st.none(), st.integers(1, 3)))
def test_hostile_track_tables(predictor, tracks, at_step, top_k):
    t, ids, xy = tracks
    dt = predictor.metadata.dt
    try:
        table = table_from_arrays(t, ids, xy)
        result = predictor.predict_tracks(table, at=None if at_step is None else at_step * dt,
                                          top_k=top_k)
    except GcfError:
        return
    prediction = result.prediction
    assert np.isfinite(prediction.trajectories).all()
    assert np.isfinite(prediction.probabilities).all()
    if len(prediction):
        np.testing.assert_allclose(prediction.probabilities.sum(axis=1), 1.0, atol=1e-9)
    assert not set(result.skipped_agents) & set(prediction.agent_ids.tolist())


CELLS = ["0", "0.1", "-2.5", "1e6", "abc", "", " ", "nan", "inf", "-inf", "1e309", "0x10",
         "1,5", '"3"', "7"]


@settings(max_examples=60, deadline=None)
@given(header=st.sampled_from(["t,agent_id,x,y", "agent_id,t,y,x", "t,agent_id,x", "", "t;a;x;y"]),
       rows=st.lists(st.lists(st.sampled_from(CELLS), min_size=2, max_size=5), max_size=12))
def test_hostile_csv_text(predictor, tmp_path_factory, header, rows):
    path = tmp_path_factory.mktemp("fuzz") / "tracks.csv"
    path.write_text("\n".join([header] + [",".join(r) for r in rows]) + "\n")
    try:
        result = predictor.predict_tracks(read_tracks_csv(path))
    except GcfError as err:
        assert str(path) in str(err) and "\n" not in str(err)
        return
    assert np.isfinite(result.prediction.trajectories).all()
