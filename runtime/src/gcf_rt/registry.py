"""Named models shipped inside the package: a name stands for an fp32 export and its twins.

Each name has a file stem in ``gcf_rt/models/``: ``<stem>.onnx`` (fp32), ``<stem>.int8.onnx``
(static int8, chosen with the name ``<name>-int8``) and ``<stem>_attn.onnx`` (fp32 with the
attention outputs, which `gcf-rt explain` picks for a name). A name may be registered before its
files ship; it then lists as not installed and is refused by name when asked for.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from importlib import resources
from pathlib import Path

from gcf_rt.contract import ModelMetadata
from gcf_rt.errors import GcfError
from gcf_rt.session import read_metadata


class Twin(str, Enum):
    """The exports of one named model."""

    FP32 = "fp32"
    INT8 = "int8"
    ATTENTION = "attention"


_SUFFIXES = {Twin.FP32: ".onnx", Twin.INT8: ".int8.onnx", Twin.ATTENTION: "_attn.onnx"}
INT8_SUFFIX = "-int8"  # appended to a name to choose its int8 twin


@dataclass(frozen=True)
class RegisteredModel:
    name: str
    stem: str  # file name stem inside gcf_rt/models/ (and of its checkpoint in gcf_train)
    preset: str  # the training preset that makes it (`gcf train --config <preset>`)

    def path(self, twin: Twin = Twin.FP32) -> Path:
        # pip installs the package as plain files, so the resource is a real path.
        return Path(str(resources.files("gcf_rt").joinpath("models", self.stem + _SUFFIXES[twin])))


# The stems keep the names the files shipped under (gcf_synth: the synthetic-ramp highway
# model). Everything that needs a shipped file asks this table for it.
# The default names are sized for a vehicle CPU; the "-large" ones are the d = 128 models they
# replaced, for users who have the compute; `highway-base` is `highway` on the Base variant, as
# accurate at lower cost (studies/README.md, "Cost and accuracy").
REGISTRY = (RegisteredModel("highway", "gcf_synth", "synth-edge"),
            RegisteredModel("pedestrian", "gcf_pedestrian", "pedestrian-edge"),
            RegisteredModel("highway-base", "gcf_synth_base", "synth-edge-base"),
            RegisteredModel("highway-large", "gcf_synth_large", "synth"),
            RegisteredModel("pedestrian-large", "gcf_pedestrian_large", "pedestrian"))
DEFAULT_MODEL = "highway"


def registered(name: str) -> RegisteredModel:
    """The entry of a registered name (``highway``, not ``highway-int8``), else GcfError."""
    for entry in REGISTRY:
        if entry.name == name:
            return entry
    raise GcfError(f"{name!r} is not a registered model name ("
                   f"{', '.join(entry.name for entry in REGISTRY)})", field="model")


def _selectable() -> dict[str, tuple[RegisteredModel, Twin]]:
    """Every accepted name: each registered name (fp32) and its ``-int8`` twin."""
    return {name: (entry, twin) for entry in REGISTRY
            for name, twin in ((entry.name, Twin.FP32), (entry.name + INT8_SUFFIX, Twin.INT8))}


def model_names() -> tuple[str, ...]:
    """Every name `resolve_model` accepts."""
    return tuple(_selectable())


def resolve_model(model: str | Path | None, *, attention: bool = False) -> Path:
    """The file for ``model``: an existing file is itself; otherwise a registered name (None: the
    default name), its attention twin when ``attention``; otherwise a value that looks like a
    path (a folder part or an .onnx suffix) is returned for the loader to refuse as missing."""
    name = DEFAULT_MODEL if model is None else str(model)
    as_path = Path(name)
    if model is not None and (as_path.is_file() or _looks_like_path(as_path)):
        return as_path
    selectable = _selectable()
    if name not in selectable:
        raise GcfError(f"{name!r} is neither a file nor a registered model name ("
                       f"{', '.join(selectable)})", field="model")
    entry, twin = selectable[name]
    if attention:
        if twin is not Twin.FP32:
            raise GcfError(f"{name!r} has no attention twin; explain with {entry.name!r} (fp32)",
                           field="model")
        twin = Twin.ATTENTION
    path = entry.path(twin)
    if not path.is_file():
        raise GcfError(f"{name!r} is registered but not installed (no {path.name} in "
                       f"{path.parent})", field="model")
    return path


def _looks_like_path(path: Path) -> bool:
    return path.suffix == ".onnx" or len(path.parts) > 1


@dataclass(frozen=True)
class ListedModel:
    """One selectable name: its file and, when installed, the file's metadata."""

    name: str
    path: Path
    metadata: ModelMetadata | None  # None: not installed


def list_models() -> tuple[ListedModel, ...]:
    """Every name `resolve_model` accepts, in registry order, with what its file says."""
    listed = []
    for name, (entry, twin) in _selectable().items():
        path = entry.path(twin)
        listed.append(ListedModel(name, path, read_metadata(path) if path.is_file() else None))
    return tuple(listed)
