"""Fixtures for the add-on tests. They run two ways, on the same files:
- with the bpy module from PyPI under the pip python3 (`python3 -m pytest -q tests`);
- inside Debian's Blender: `blender -b --factory-startup --python-exit-code 1 --python
  tests/blender/run_in_blender.py` (scripts/test_blender.sh).
Without bpy (neither Blender nor the module) this folder is skipped."""
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / ".." / "shared" / "data"

if importlib.util.find_spec("bpy") is None:
    collect_ignore_glob = ["test_*.py"]
else:
    sys.path.insert(0, str(ROOT / "addon"))
    sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="session")
def addon():
    import bpy  # noqa: F401
    import spharm_tools

    spharm_tools.register()
    yield spharm_tools
    spharm_tools.unregister()


@pytest.fixture
def ctx(addon):
    """An empty scene with the add-on registered; returns bpy.context."""
    import bpy

    if bpy.context.object is not None and bpy.context.object.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context


@pytest.fixture
def data():
    if not DATA.is_dir():
        pytest.skip(f"shared data not found at {DATA.resolve()} (../shared next to the repo)")
    return DATA
