"""Named models shipped as package data: a name stands for an fp32 export and its twins.

A name's files lie in its package's ``models/`` folder: ``<name>.onnx`` (fp32),
``<name>.int8.onnx`` (static int8, chosen with the name ``<name>-int8``) and ``<name>.attn.onnx``
(fp32 with the attention outputs, which `gcf-rt explain` picks for a name); its checkpoint in
gcf_train is ``<name>.pt``. The MIT models ship in ``gcf_rt`` itself; the research-use ones
(trained on ETH/UCY, MODEL_LICENSES.md) in ``gcf_rt_research`` (``pip install
gcf-rt-research``), so that a product image with plain ``gcf-rt`` holds only MIT weights. A name
whose package is not installed lists as not installed and is refused with how to get it.
"""
from __future__ import annotations

import importlib.util
import sys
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


SUFFIXES = {Twin.FP32: ".onnx", Twin.INT8: ".int8.onnx", Twin.ATTENTION: ".attn.onnx"}
INT8_SUFFIX = "-int8"  # appended to a name to choose its int8 twin
RESEARCH_PACKAGE, RESEARCH_DISTRIBUTION = "gcf_rt_research", "gcf-rt-research"
INSTALL_RESEARCH = "from a checkout of this project: pip install ./runtime/research"


@dataclass(frozen=True)
class RegisteredModel:
    name: str  # also the stem of its files
    preset: str  # the training preset that makes it (`gcf train --config <preset>`)
    package: str = "gcf_rt"  # the package whose models/ folder holds its files

    def installed(self) -> bool:
        return importlib.util.find_spec(self.package) is not None

    def models_dir(self) -> Path:
        """Its package's models/ folder; GcfError, with how to install it, when it is absent."""
        if not self.installed():
            raise GcfError(f"{self.name!r} is registered but not installed: it ships in "
                           f"{RESEARCH_DISTRIBUTION} (research use only, MODEL_LICENSES.md); "
                           f"{INSTALL_RESEARCH}", field="model")
        # pip installs the package as plain files, so the resource is a real path.
        return Path(str(resources.files(self.package).joinpath("models")))

    def path(self, twin: Twin = Twin.FP32) -> Path:
        return self.models_dir() / f"{self.name}{SUFFIXES[twin]}"


# Everything that needs a shipped file asks this table for it.
# The default names are sized for a vehicle CPU; the "-large" ones are the d = 128 models they
# replaced, for users who have the compute; `highway-base` is `highway` on the Base variant, as
# accurate at lower cost (studies/README.md, "Cost and accuracy").
REGISTRY = (RegisteredModel("highway", "highway"),
            RegisteredModel("pedestrian", "pedestrian", RESEARCH_PACKAGE),
            RegisteredModel("highway-base", "highway-base"),
            RegisteredModel("highway-large", "highway-large"),
            RegisteredModel("pedestrian-large", "pedestrian-large", RESEARCH_PACKAGE))
# The file stems the models shipped under until 0.2.0, accepted as names until 0.3.0.
RENAMED = {"gcf_synth": "highway", "gcf_synth_base": "highway-base",
           "gcf_synth_large": "highway-large", "gcf_pedestrian": "pedestrian",
           "gcf_pedestrian_large": "pedestrian-large"}
DEFAULT_MODEL = "highway"


def renamed(old: str, new: str, kind: str) -> str:
    """``new``, after a one-line warning on stderr that ``old`` is a name from before 0.2.0."""
    print(f"warning: the {kind} {old!r} is now called {new!r}; the old name is accepted "
          "until 0.3.0", file=sys.stderr)
    return new


def current_name(name: str) -> str:
    """A registered name as it is today (an old stem, with its warning, as its new name)."""
    base, int8 = (name[:-len(INT8_SUFFIX)], INT8_SUFFIX) if name.endswith(INT8_SUFFIX) \
        else (name, "")
    return renamed(name, RENAMED[base] + int8, "model") if base in RENAMED else name


def registered(name: str) -> RegisteredModel:
    """The entry of a registered name (``highway``, not ``highway-int8``), else GcfError."""
    name = current_name(name)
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
    name = current_name(name)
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
        raise GcfError(f"{name!r} is registered but its file is missing (no {path.name} in "
                       f"{path.parent})", field="model")
    return path


def _looks_like_path(path: Path) -> bool:
    return path.suffix == ".onnx" or len(path.parts) > 1


@dataclass(frozen=True)
class ListedModel:
    """One selectable name: its file and, when installed, the file's metadata."""

    name: str
    path: Path | None  # None: its package is not installed
    metadata: ModelMetadata | None  # None: not installed


def list_models() -> tuple[ListedModel, ...]:
    """Every name `resolve_model` accepts, in registry order, with what its file says."""
    listed = []
    for name, (entry, twin) in _selectable().items():
        path = entry.path(twin) if entry.installed() else None
        listed.append(ListedModel(name, path, read_metadata(path)
                                  if path is not None and path.is_file() else None))
    return tuple(listed)
