"""gcf-rt: the lean GContextFormer runtime (numpy + onnxruntime, no torch).

It also owns the scene contract that training and export reuse: `SceneSpec`, track loading and
resampling, scene building and the reversible `TargetFrame`.
"""
from gcf_rt.errors import GcfError
from gcf_rt.grid import GridTracks, resample
from gcf_rt.normalize import TargetFrame
from gcf_rt.online import OnlinePredictor
from gcf_rt.predictor import Predictor
from gcf_rt.results import Prediction, TrackPrediction
from gcf_rt.scene import NormalizedScenes, Scenes, build_scenes, normalize
from gcf_rt.spec import SceneSpec
from gcf_rt.track_csv import read_tracks_csv
from gcf_rt.tracks import ColumnMap, TrackTable, table_from_arrays
from gcf_rt.version import __version__

__all__ = ["ColumnMap", "GcfError", "GridTracks", "NormalizedScenes", "OnlinePredictor",
           "Prediction", "Predictor", "SceneSpec", "Scenes", "TargetFrame", "TrackPrediction",
           "TrackTable", "build_scenes", "normalize", "read_tracks_csv", "resample",
           "table_from_arrays", "__version__"]
