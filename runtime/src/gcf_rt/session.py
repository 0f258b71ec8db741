"""Opening a gcf ONNX file: the session options, provider fallback, metadata and I/O checks."""
from __future__ import annotations

import logging
from collections.abc import Sequence
from enum import Enum
from pathlib import Path

import onnxruntime as ort

from gcf_rt.contract import INPUT_NAMES, OUTPUT_NAMES, ModelMetadata, input_shapes
from gcf_rt.errors import GcfError

log = logging.getLogger(__name__)

# Session defaults, kept here alone so that a latency study changes them in one place.
GRAPH_OPTIMIZATION = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
EXECUTION_MODE = ort.ExecutionMode.ORT_SEQUENTIAL
DEFAULT_PROVIDERS = ("CPUExecutionProvider",)


class Arena(str, Enum):
    """onnxruntime's CPU memory arena for the model's intermediate tensors.

    ``on`` keeps the arena at its peak (fastest; memory grows with the largest batch run),
    ``off`` allocates each tensor from the heap, ``shrink`` keeps the arena but returns its
    unused memory after every run.
    """

    ON = "on"
    OFF = "off"
    SHRINK = "shrink"

    @classmethod
    def parse(cls, value: Arena | str) -> Arena:
        try:
            return cls(value)
        except ValueError:
            raise GcfError(f"arena must be one of {', '.join(a.value for a in cls)}, got "
                           f"{value!r}") from None


DEFAULT_ARENA = Arena.ON


def session_options(threads: int | None = None,
                    arena: Arena | str = DEFAULT_ARENA) -> ort.SessionOptions:
    """The options every `Predictor` session is built with; ``threads`` sets intra-op threads."""
    options = ort.SessionOptions()
    options.graph_optimization_level = GRAPH_OPTIMIZATION
    options.execution_mode = EXECUTION_MODE
    options.enable_cpu_mem_arena = Arena.parse(arena) is not Arena.OFF
    if threads is not None:
        if threads < 1:
            raise GcfError(f"threads must be at least 1, got {threads}")
        options.intra_op_num_threads = threads
    return options


def run_options(arena: Arena | str = DEFAULT_ARENA) -> ort.RunOptions:
    """The options of every run: with ``shrink``, the arena returns unused memory afterwards."""
    options = ort.RunOptions()
    if Arena.parse(arena) is Arena.SHRINK:
        options.add_run_config_entry("memory.enable_memory_arena_shrinkage", "cpu:0")
    return options


def open_model(path: Path, threads: int | None = None,
               providers: Sequence[str] = DEFAULT_PROVIDERS, arena: Arena | str = DEFAULT_ARENA
               ) -> tuple[ModelMetadata, ort.InferenceSession]:
    """One session over the file, then its metadata and I/O checked against the contract."""
    if not path.is_file():
        raise GcfError("no such model file", path=str(path))
    available = ort.get_available_providers()
    usable = [p for p in providers if p in available]
    session = _load(path, session_options(threads, arena), usable or list(DEFAULT_PROVIDERS))
    metadata = ModelMetadata.from_props(session.get_modelmeta().custom_metadata_map, str(path))
    fallen = [p for p in providers if p not in session.get_providers()]
    if fallen:
        log.warning("execution providers %s are not usable here; running on %s", fallen,
                    session.get_providers())
    _check_io(session, metadata, str(path))
    return metadata, session


def read_metadata(path: str | Path) -> ModelMetadata:
    """The checked metadata of an ONNX file, without optimising its graph for inference."""
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    session = _load(Path(path), options, list(DEFAULT_PROVIDERS))
    return ModelMetadata.from_props(session.get_modelmeta().custom_metadata_map, str(path))


def _load(path: Path, options: ort.SessionOptions,
          providers: list[str]) -> ort.InferenceSession:
    try:
        return ort.InferenceSession(str(path), options, providers=providers)
    except Exception as err:  # onnxruntime raises several unrelated types for a bad file
        raise GcfError(f"cannot load ONNX model: {str(err).splitlines()[0]}", path=str(path)) \
            from None


def _check_io(session: ort.InferenceSession, metadata: ModelMetadata, source: str) -> None:
    """Refuse a model whose inputs/outputs differ from the export contract or its own metadata."""
    inputs = {arg.name: arg for arg in session.get_inputs()}
    outputs = [arg.name for arg in session.get_outputs()]
    if set(inputs) != set(INPUT_NAMES) or tuple(outputs[:len(OUTPUT_NAMES)]) != OUTPUT_NAMES:
        raise GcfError(f"model I/O {sorted(inputs)} -> {outputs} is not the gcf contract "
                       f"{list(INPUT_NAMES)} -> {list(OUTPUT_NAMES)}", path=source)
    for name, dims in input_shapes(metadata.t_obs, metadata.n_max).items():
        shape = tuple(inputs[name].shape[1:])
        fixed_mismatch = any(isinstance(d, int) and d != e for d, e in zip(shape, dims))
        if len(shape) != len(dims) or fixed_mismatch:
            raise GcfError(f"input {name} has shape {inputs[name].shape}, metadata implies "
                           f"[B, {', '.join(map(str, dims))}]", path=source)
