"""Fixtures shared by every test room."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("STELAEVIS_SHARED_DATA") or REPO.parent / "shared" / "data")
SAMPLE_DATA = REPO / "sample_data"


def in_ci() -> bool:
    """True where the ``CI`` environment variable is set (CI services set ``CI=true``)."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def shared_data_expected() -> bool:
    """The real scans must be there in CI, and wherever STELAEVIS_SHARED_DATA names them."""
    return in_ci() or bool(os.environ.get("STELAEVIS_SHARED_DATA"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real scans (../shared/data).

    In CI (``CI`` set) or with STELAEVIS_SHARED_DATA set, a missing folder fails every test
    that uses it; only a developer checkout without the folder skips them, with the reason.
    """
    if not SHARED_DATA.is_dir():
        why = f"real scans not found at {SHARED_DATA}"
        if shared_data_expected():
            pytest.fail(f"{why}: they are expected here (CI is set, or STELAEVIS_SHARED_DATA "
                        "names them)", pytrace=False)
        pytest.skip(f"{why} (a checkout without ../shared/data; CI has it; set "
                    "STELAEVIS_SHARED_DATA to point elsewhere)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def shared_scan(shared_data):
    """``shared_scan(name)``: the path of one real scan; a missing file fails (the folder is
    there, so its listed scans are expected)."""
    def get(name: str) -> Path:
        path = shared_data / name
        if not path.is_file():
            pytest.fail(f"{name} is missing from {shared_data}", pytrace=False)
        return path

    return get


@pytest.fixture(scope="session")
def sample_data_dir() -> Path:
    return SAMPLE_DATA
