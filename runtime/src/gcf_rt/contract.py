"""The names every part of gcf shares, each defined here once.

Training, export, the runtime, the benches and `explain` import them: the ONNX graph's I/O names,
the attention-map names, the model variants, and the model facts carried in an
ONNX file's ``metadata_props`` with their validation. The C++ library cannot import Python, so
``tests/test_cpp_constants.py`` checks that its copies equal these.

Each metadata fact is its own key, ``gcf.<name>``, whose value is JSON (numbers, booleans, strings,
or an object for the validation metrics), so that the C++ runtime can read scalars without a JSON
library and Python reads them with ``json.loads``.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from functools import cached_property
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.normalize import CONVENTION, CONVENTION_VERSION, STATIONARY_EPS
from gcf_rt.spec import SceneSpec

if TYPE_CHECKING:
    from gcf_rt.scene import NormalizedScenes

# --- The ONNX graph: inputs in the target frame, outputs ranked by probability. ---------------
TARGET_OBS, NEIGHBOR_OBS, NEIGHBOR_MASK = "target_obs", "neighbor_obs", "neighbor_mask"
TRAJECTORIES, PROBABILITIES, MODE_INDICES = "trajectories", "probabilities", "mode_indices"
INPUT_NAMES = (TARGET_OBS, NEIGHBOR_OBS, NEIGHBOR_MASK)
# A model exported with attention has more outputs after these, named by `attention_output`.
OUTPUT_NAMES = (TRAJECTORIES, PROBABILITIES, MODE_INDICES)


def input_shapes(t_obs: int, n_max: int) -> dict[str, tuple[int, ...]]:
    """Each input's shape after the batch axis."""
    return {TARGET_OBS: (t_obs, 2), NEIGHBOR_OBS: (n_max, t_obs, 2), NEIGHBOR_MASK: (n_max,)}


def model_feed(inputs: NormalizedScenes) -> dict[str, np.ndarray]:
    """A session's input feed: `NormalizedScenes` fields carry the graph's input names."""
    feed = {name: getattr(inputs, name) for name in INPUT_NAMES}
    feed[NEIGHBOR_MASK] = feed[NEIGHBOR_MASK].astype(bool, copy=False)
    return feed

# --- Attention maps (paper section 3.4.1): the names the model modules give their maps. -------
ALPHA, CONTEXT_WEIGHT, SELF_ATTENTION = "alpha", "context_weight", "self_attention"
# The pairwise readings of eqs. (9)-(10) weigh every mode against every other: a K x K map.
CONTEXT_ATTENTION = "context_attention"
BETA, GATE, CROSS_STANDARD, CROSS_ENHANCED = "beta", "gate", "cross_standard", "cross_enhanced"
ENCODER_MAPS = (ALPHA, CONTEXT_WEIGHT, CONTEXT_ATTENTION, SELF_ATTENTION)
DECODER_MAPS = (BETA, GATE, CROSS_STANDARD, CROSS_ENHANCED)
# Axis names of each raw map, batch axis left out.
ATTENTION_AXES: dict[str, tuple[str, ...]] = {
    ALPHA: ("head", "mode_id"), CONTEXT_WEIGHT: ("head", "mode_id"),
    CONTEXT_ATTENTION: ("head", "mode_id", "mode_id"), SELF_ATTENTION: ("head", "mode_id", "mode_id"), BETA: ("head", "slot"),
    GATE: ("rank", "gate_dim"), CROSS_STANDARD: ("head", "rank", "slot"),
    CROSS_ENHANCED: ("head", "rank", "slot")}
ATTENTION_PREFIX = "attn_"
ENCODER, DECODER = "encoder", "decoder"


def attention_map_key(stack: str, layer: int, name: str) -> str:
    """The model's key for a layer's map, e.g. ``encoder0_alpha``."""
    return f"{stack}{layer}_{name}"


def attention_output(map_key: str) -> str:
    """The ONNX output name of a map key, e.g. ``attn_encoder0_alpha``."""
    return ATTENTION_PREFIX + map_key


# --- Model variants: switches (encoder, decoder) of the one model (paper section 3.3). --------
VARIANTS: dict[str, tuple[str, str]] = {
    "base": ("standard", "standard"),
    "g-mae": ("mae", "standard"),
    "g-hid": ("standard", "hid"),
    "gcf": ("mae", "hid"),
}


# --- Model facts in metadata_props. -----------------------------------------------------------
# The compatibility rule (README, "Model metadata"): a runtime reads every schema from
# MIN_SCHEMA_VERSION up to its own SCHEMA_VERSION. A key added after schema 1 is optional in an
# older model and then takes its default (KEYS_SINCE); a newer schema needs a newer runtime.
SCHEMA_VERSION = 3  # 2: agent_type and temperature; 3: license
MIN_SCHEMA_VERSION = 1
UNSPECIFIED_LICENSE = "unspecified"
KEYS_SINCE: dict[str, tuple[int, Any]] = {"agent_type": (2, "unknown"), "temperature": (2, 1.0),
                                          "license": (3, UNSPECIFIED_LICENSE)}
KEY_PREFIX = "gcf."
# Integers above this are not a trajectory model's; refusing them keeps buffer sizes sane.
MAX_DIMENSION = 1 << 16


def check_top_k(top_k: int, limit: int, message: str) -> None:
    """Refuse a top-k that is not an integer in 1..``limit``; ``message`` may use ``{top_k}`` and
    ``{limit}``."""
    integer = isinstance(top_k, (int, np.integer)) and not isinstance(top_k, bool)
    if not (integer and 1 <= top_k <= limit):
        shown = top_k if integer else repr(top_k)
        raise GcfError(message.format(top_k=shown, limit=limit))


@dataclass(frozen=True)
class ModelMetadata:
    """Everything a runtime must know about an exported model (shapes, time base, frame)."""

    dt: float
    t_obs: int
    t_pred: int
    k_modes: int
    top_k: int
    n_max: int
    radius: float
    target_as_neighbor: bool
    variant: str
    data: str
    agent_type: str  # what the training tracks were: "vehicle", "pedestrian", ... or "unknown"
    license: str  # the terms of the weights, from the training data's ("MIT", research only, ...)
    package_version: str
    checkpoint_sha256: str
    with_attention: bool = False
    precision: str = "fp32"  # "fp32", "int8" (dynamic quantization) or "int8-static" (QDQ)
    # The graph's probabilities are softmax(score / temperature) over the kept top-k; > 0.
    temperature: float = 1.0
    val_metrics: dict[str, float] = field(default_factory=dict)
    convention: str = CONVENTION
    convention_version: int = CONVENTION_VERSION
    stationary_eps: float = STATIONARY_EPS
    schema_version: int = SCHEMA_VERSION

    @classmethod
    def for_spec(cls, spec: SceneSpec, **facts: Any) -> ModelMetadata:
        """The metadata of a model built on ``spec``; ``facts`` are the fields beyond it."""
        return cls(**spec.to_dict(), **facts)

    @cached_property  # metadata never changes; every prediction asks for the spec
    def spec(self) -> SceneSpec:
        return SceneSpec(**{f.name: getattr(self, f.name) for f in fields(SceneSpec)})

    def to_props(self) -> dict[str, str]:
        """The ``metadata_props`` entries: key ``gcf.<name>``, JSON value."""
        return {KEY_PREFIX + k: json.dumps(v, sort_keys=True) for k, v in asdict(self).items()}

    @classmethod
    def from_props(cls, props: Mapping[str, str], source: str = "model") -> ModelMetadata:
        """Parse and check the entries, as the C++ reader does: refuse missing keys, values of
        the wrong JSON type or out of range, foreign conventions or schemas, unknown variants,
        a top-k outside 1..K, a temperature that is not a positive finite number and an invalid
        scene spec."""
        # Without a schema key the model is read as the current schema, so that a file with no
        # gcf keys at all reports its first missing key in field order.
        schema = (_parse_value(props, "schema_version", "int", source)
                  if KEY_PREFIX + "schema_version" in props else SCHEMA_VERSION)
        if not MIN_SCHEMA_VERSION <= schema <= SCHEMA_VERSION:
            raise GcfError(f"metadata schema {schema} is outside the schemas this runtime reads "
                           f"({MIN_SCHEMA_VERSION} to {SCHEMA_VERSION})", path=source)
        values = {f.name: _parse_value(props, f.name, f.type, source, schema)
                  for f in fields(cls)}
        if (values["convention"], values["convention_version"]) != (CONVENTION,
                                                                    CONVENTION_VERSION):
            raise GcfError(f"normalization convention {values['convention']} "
                           f"v{values['convention_version']} is not the supported {CONVENTION} "
                           f"v{CONVENTION_VERSION}", path=source)
        if values["stationary_eps"] != STATIONARY_EPS:
            raise GcfError(f"stationary threshold {values['stationary_eps']} differs from this "
                           f"runtime's {STATIONARY_EPS}", path=source)
        if values["variant"] not in VARIANTS:
            raise GcfError(f"unknown variant {values['variant']!r}", path=source)
        if not (math.isfinite(values["temperature"]) and values["temperature"] > 0):
            # float(): JSON 0 and 0.0 read alike, and the C++ reader words it the same way
            raise GcfError(f"temperature={float(values['temperature'])} must be a positive "
                           f"finite number",
                           path=source)
        metadata = cls(**values)
        try:
            check_top_k(metadata.top_k, metadata.k_modes,
                        "top_k={top_k} must be between 1 and k_modes={limit}")
            metadata.spec  # noqa: B018 - building the SceneSpec validates it
        except GcfError as err:
            raise GcfError(err.reason, path=source) from None
        return metadata


# JSON type each field annotation needs, and how to say it; bool is no number in JSON.
_JSON_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "float": ((int, float), "a number"), "int": ((int,), "an integer"),
    "bool": ((bool,), "true or false"), "str": ((str,), "a string"),
    "dict[str, float]": ((dict,), "an object")}


def _parse_value(props: Mapping[str, str], name: str, annotation: str, source: str,
                 schema: int = SCHEMA_VERSION) -> Any:
    key = KEY_PREFIX + name
    since, default = KEYS_SINCE.get(name, (MIN_SCHEMA_VERSION, None))
    if key not in props and schema < since:
        return default
    if key not in props:
        raise GcfError(f"metadata key {key!r} is missing; this is not a gcf export "
                       f"(re-export it with `gcf export`)", path=source)
    types, expected = _JSON_TYPES[annotation]
    try:
        value = json.loads(props[key])
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
        raise GcfError(f"metadata key {key!r} is not JSON {expected}: {props[key]!r}",
                       path=source)
    if annotation == "int" and not 0 <= value <= MAX_DIMENSION:
        raise GcfError(f"metadata key {key!r} is out of range: {value}", path=source)
    return value
