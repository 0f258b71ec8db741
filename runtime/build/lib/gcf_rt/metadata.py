"""Model facts carried in an ONNX file's ``metadata_props``: the one schema, writer-neutral.

Each fact is its own key, ``gcf.<name>``, whose value is JSON (numbers, booleans, strings, or an
object for the validation metrics), so that the C++ runtime can read scalars without a JSON
library and Python reads them with ``json.loads``.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Mapping

from gcf_rt.errors import GcfError
from gcf_rt.normalize import CONVENTION, CONVENTION_VERSION, STATIONARY_EPS
from gcf_rt.spec import SceneSpec

SCHEMA_VERSION = 1
KEY_PREFIX = "gcf."
VARIANTS = ("base", "g-mae", "g-hid", "gcf")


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
    package_version: str
    checkpoint_sha256: str
    with_attention: bool = False
    precision: str = "fp32"  # "fp32" or "int8" (onnxruntime dynamic quantization)
    val_metrics: dict[str, float] = field(default_factory=dict)
    convention: str = CONVENTION
    convention_version: int = CONVENTION_VERSION
    stationary_eps: float = STATIONARY_EPS
    schema_version: int = SCHEMA_VERSION

    @property
    def spec(self) -> SceneSpec:
        return SceneSpec(dt=self.dt, t_obs=self.t_obs, t_pred=self.t_pred, n_max=self.n_max,
                         radius=self.radius, target_as_neighbor=self.target_as_neighbor)

    def to_props(self) -> dict[str, str]:
        """The ``metadata_props`` entries: key ``gcf.<name>``, JSON value."""
        return {KEY_PREFIX + k: json.dumps(v, sort_keys=True) for k, v in asdict(self).items()}

    @classmethod
    def from_props(cls, props: Mapping[str, str], source: str = "model") -> ModelMetadata:
        """Parse and check the entries; refuse missing keys and foreign conventions or schemas."""
        values: dict[str, Any] = {}
        for f in fields(cls):
            key = KEY_PREFIX + f.name
            if key not in props:
                raise GcfError(f"metadata key {key!r} is missing; this is not a gcf export "
                               f"(re-export it with `gcf export`)", path=source)
            try:
                values[f.name] = json.loads(props[key])
            except json.JSONDecodeError:
                raise GcfError(f"metadata key {key!r} is not JSON: {props[key]!r}",
                               path=source) from None
        if values["schema_version"] != SCHEMA_VERSION:
            raise GcfError(f"metadata schema {values['schema_version']} is not the supported "
                           f"{SCHEMA_VERSION}", path=source)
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
        return cls(**values)


def read_metadata(path: str) -> ModelMetadata:
    """Read the metadata of an ONNX file through onnxruntime (no onnx package needed)."""
    import onnxruntime as ort

    try:
        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
        session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime raises several unrelated types for a bad file
        raise GcfError(f"cannot load ONNX model: {str(err).splitlines()[0]}", path=str(path)) \
            from None
    return ModelMetadata.from_props(session.get_modelmeta().custom_metadata_map, str(path))
