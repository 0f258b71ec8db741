"""Fixtures shared by the product's and the studies' tests: the ETH/UCY data gate, the isolated
scene cache, a tiny trained checkpoint."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent


@pytest.fixture(scope="session")
def eth_ucy_root() -> Path:
    """``$GCF_DATA_DIR`` with eth_ucy/ in it; skips when absent, fails under GCF_REQUIRE_DATA=1."""
    root = Path(os.environ.get("GCF_DATA_DIR", ROOT.parent / "shared" / "data"))
    if not (root / "eth_ucy").is_dir():
        message = f"ETH/UCY data not found under {root} (set GCF_DATA_DIR)"
        if os.environ.get("GCF_REQUIRE_DATA") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return root


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch) -> None:
    """Tests never read or write the user's scene cache."""
    monkeypatch.setenv("GCF_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "scene-cache"))


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """A run directory trained with the tiny smoke preset (seconds on 2 cores)."""
    from gcf_train.config import load_config
    from gcf_train.train import train

    os.environ.setdefault("GCF_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "scene-cache"))
    out = tmp_path_factory.mktemp("smoke-run")
    train(load_config("smoke"), out, show_progress=False)
    return out

