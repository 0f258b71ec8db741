"""The C++ library's copies of the shared names equal the Python ones (gcf_rt.contract and co).

C++ cannot import Python, so these read the C++ sources: a rename on one side fails here.
"""
from __future__ import annotations

import re
from dataclasses import fields
from pathlib import Path

from gcf_rt import contract, grid
from gcf_rt.contract import ModelMetadata
from gcf_rt.tracks import ColumnMap
from gcf_rt.normalize import CONVENTION, CONVENTION_VERSION, STATIONARY_EPS
from gcf_rt.predictor import DEFAULT_MAX_BATCH
from gcf_rt.spec import SceneSpec

CPP = Path(__file__).resolve().parents[1] / "cpp"


def _source(relative: str) -> str:
    return (CPP / relative).read_text()


def _constant(relative: str, name: str) -> str:
    """The literal after ``name =`` in a C++ declaration, quotes stripped."""
    match = re.search(rf"\b{name}\s*=\s*([^;]+);", _source(relative))
    assert match, f"{name} not found in cpp/{relative}"
    return match[1].strip().strip('"')


def _struct_defaults(relative: str, struct: str) -> dict[str, str]:
    body = re.search(rf"struct {struct} \{{(.*?)\n\}};", _source(relative), re.S)
    assert body, f"struct {struct} not found in cpp/{relative}"
    return {name: value.strip().strip('"') for name, value in
            re.findall(r"^\s+[\w:]+ (\w+) = ([^;]+);", body[1], re.M)}


def test_graph_io_names():
    header = "src/model_session.hpp"
    cpp = [_constant(header, name) for name in
           ("kTargetObs", "kNeighborObs", "kNeighborMask", "kTrajectories", "kProbabilities",
            "kModeIndices")]
    assert tuple(cpp) == contract.INPUT_NAMES + contract.OUTPUT_NAMES


def test_variants():
    listed = re.search(r"kVariants\[\]\s*=\s*\{([^}]*)\}", _source("src/metadata.cpp"))
    assert listed
    assert re.findall(r'"([^"]+)"', listed[1]) == list(contract.VARIANTS)


def test_metadata_schema_and_limits():
    assert _constant("include/gcf/metadata.hpp", "kMetadataPrefix") == contract.KEY_PREFIX
    assert int(_constant("include/gcf/metadata.hpp", "kSchemaVersion")) == contract.SCHEMA_VERSION
    assert eval(_constant("src/metadata.cpp", "kMaxDimension")) == contract.MAX_DIMENSION


def test_metadata_keys_in_field_order_with_their_json_types():
    """The reader asks for every key, in the dataclass order (so that the first missing key named
    is the same) and as the JSON type the Python field has."""
    reads = re.findall(r"m\.(\w+) = read\.(\w+)\(\"(\w+)\"\)", _source("src/metadata.cpp"))
    kinds = {"float": "number", "int": "integer", "bool": "flag", "str": "text",
             "dict[str, float]": "object"}
    expected = [(f.name, kinds[f.type], f.name) for f in fields(ModelMetadata)]
    cpp_names = {"val_metrics": "val_metrics_json"}
    assert reads == [(cpp_names.get(n, n), kind, key) for n, kind, key in expected]


def test_frame_convention_and_grid():
    header = "include/gcf/contract.hpp"
    assert _constant(header, "kConvention") == CONVENTION
    assert int(_constant(header, "kConventionVersion")) == CONVENTION_VERSION
    assert float(_constant(header, "kStationaryEps")) == STATIONARY_EPS
    assert float(_constant(header, "kGapTolerance")) == grid.GAP_TOLERANCE


def test_column_and_spec_defaults():
    columns = _struct_defaults("include/gcf/track_csv.hpp", "ColumnMap")
    assert columns == {f.name: getattr(ColumnMap(), f.name) for f in fields(ColumnMap)}
    spec = _struct_defaults("include/gcf/contract.hpp", "SceneSpec")
    python = {f.name: str(getattr(SceneSpec(), f.name)) for f in fields(SceneSpec)}
    assert {k: v.lower() for k, v in spec.items()} == {k: v.lower() for k, v in python.items()}


def test_predictor_options():
    options = _struct_defaults("include/gcf/predictor.hpp", "Options")
    assert int(options["max_batch"]) == DEFAULT_MAX_BATCH
