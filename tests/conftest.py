"""Shared test set-up: quiet Warp, CPU device, one kernel cache (WARP_CACHE_PATH) for the run."""

from __future__ import annotations

from pathlib import Path

import pytest

from farm_warp import quiet_warp

quiet_warp()

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
ASAP_DIR = SHARED_DATA / "asap_smpl"


@pytest.fixture(scope="session")
def asap_dir() -> Path:
    """The real ASAP SMPL clips in ../shared/data (skips where that folder is absent)."""
    if not any(ASAP_DIR.glob("*.npz")):
        pytest.skip(f"real AMASS-layout clips not found in {ASAP_DIR} (../shared/data/asap_smpl beside the checkout)")
    return ASAP_DIR


@pytest.fixture(scope="session")
def embedded_library():
    """The embedded default dataset (retargeted once, then cached in FARM_WARP_CACHE)."""
    from farm_warp.motion.deepmimic import default_library

    return default_library(progress=False)
