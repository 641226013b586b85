"""Fixtures shared by the core tests (plain Python and numpy, no Blender): the add-on package
importable as `spharm_tools`, and the real meshes of ../shared/data beside the repository."""
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# The tree's package, unless PYTHONPATH already points at a build of it elsewhere.
if importlib.util.find_spec("spharm_tools") is None:
    sys.path.insert(0, str(ROOT / "addon"))


@pytest.fixture(scope="session")
def shared_data():
    """Path of ../shared/data (relative to the repository root); skips the test without it."""
    data = ROOT / ".." / "shared" / "data"
    if not data.is_dir():
        pytest.skip(f"needs the shared meshes at {data} (../shared beside the repository)")
    return data
