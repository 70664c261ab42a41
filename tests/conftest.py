"""Shared pytest fixtures (keep generic: other test modules add their own)."""

from __future__ import annotations

import pytest

from casretarget.base import data_paths


@pytest.fixture(scope="session")
def mocap_dir():
    """Folder of the real recordings [path]; skips the test when it is absent."""
    d = data_paths.mocap_dir()
    if d is None:
        where = ", ".join(str(p) for p in data_paths.candidate_mocap_dirs())
        pytest.skip(f"real recordings not found at {where}; set CASRETARGET_MOCAP_DIR")
    return d
