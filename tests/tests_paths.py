"""Paths shared by the tests: the repository root and the shared real-data folder."""

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED_REAL = REPO.parent / "shared" / "data" / "real"
