"""What a product image installs: the gcf-rt wheel holds the runtime and the MIT models only;
the research-use models are the gcf-rt-research wheel's, which requires gcf-rt of its version."""
from __future__ import annotations

import email
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from gcf_rt.registry import REGISTRY, RESEARCH_PACKAGE, SUFFIXES

RUNTIME = Path(__file__).resolve().parents[1]


def build_wheel(project: Path, out: Path) -> zipfile.ZipFile:
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                           "--no-build-isolation", "-q", "-w", str(out), str(project)],
                          capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        pytest.fail(f"pip wheel {project.name}: {done.stderr[-2000:]}")
    (wheel,) = out.glob("*.whl")
    return zipfile.ZipFile(wheel)


def metadata(wheel: zipfile.ZipFile) -> email.message.Message:
    (name,) = [n for n in wheel.namelist() if n.endswith(".dist-info/METADATA")]
    return email.message_from_bytes(wheel.read(name))


def test_the_runtime_wheel_holds_only_mit_models(tmp_path):
    wheel = build_wheel(RUNTIME, tmp_path)
    models = sorted(Path(n).name for n in wheel.namelist() if n.endswith(".onnx"))
    assert models == sorted(f"{entry.name}{suffix}" for entry in REGISTRY
                            if entry.package == "gcf_rt" for suffix in SUFFIXES.values())
    assert not [n for n in wheel.namelist() if "pedestrian" in n or "MODEL_LICENSES" in n]
    assert metadata(wheel)["License-Expression"] == "MIT"


def test_the_research_wheel_holds_the_pedestrian_models_at_the_runtimes_version(tmp_path):
    wheel = build_wheel(RUNTIME / "research", tmp_path)
    models = sorted(Path(n).name for n in wheel.namelist() if n.endswith(".onnx"))
    assert models == sorted(f"{entry.name}{suffix}" for entry in REGISTRY
                            if entry.package == RESEARCH_PACKAGE for suffix in SUFFIXES.values())
    meta = metadata(wheel)
    version = (RUNTIME / "src" / "gcf_rt" / "VERSION").read_text().strip()
    assert meta["Version"] == version
    assert meta.get_all("Requires-Dist") == [f"gcf-rt=={version}"]
    assert meta["License-Expression"] == "LicenseRef-ETH-UCY-research-use"
