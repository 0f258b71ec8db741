"""bench/side_by_side.py: every round times every model in turn, and each keeps its median."""
from __future__ import annotations

from pathlib import Path

from bench import side_by_side


def test_rounds_interleave_the_models_and_keep_each_median():
    order: list[str] = []
    times = iter([1.0, 10.0, 3.0, 30.0, 2.0, 20.0])

    def fake_round(onnx: Path) -> dict[str, float]:
        order.append(onnx.name)
        return {"b64_t1": next(times)}

    found = side_by_side.interleaved({"a": Path("a.onnx"), "b": Path("b.onnx")}, 3, fake_round)
    assert order == ["a.onnx", "b.onnx"] * 3
    assert found["a"]["cpp_ms_per_agent"] == {"b64_t1": 2.0}
    assert found["b"]["cpp_ms_per_agent"] == {"b64_t1": 20.0}
    assert [r["b64_t1"] for r in found["b"]["cpp_rounds"]] == [10.0, 30.0, 20.0]
