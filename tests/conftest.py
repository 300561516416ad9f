"""Test-wide settings: no network (rerun analytics off), headless plots, paths to shared data."""
import os
from pathlib import Path

import pytest

os.environ.setdefault("RERUN_ANALYTICS", "0")
os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]
#: ../shared beside the checkout (read-only real recordings); tests needing it skip without it.
SHARED = REPO.parent / "shared"
SHARED_DATA = SHARED / "data"


def shared_file(rel: str) -> Path:
    p = SHARED_DATA / rel
    if not p.exists():
        pytest.skip(f"shared data not present: {p}")
    return p


@pytest.fixture
def shared():
    return shared_file
