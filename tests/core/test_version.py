"""The version has one home, addon/spharm_tools/_version.py; the two literals Blender reads
without running the package are held to it, and the two wheels' builds read it."""
import ast
import tomllib
from pathlib import Path

import pytest

from spharm_tools import _version

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "addon" / "spharm_tools"


def test_bl_info_is_a_literal_blender_3_can_list():
    """Blender 3.x lists add-ons by ast.literal_eval of bl_info, without importing them: a
    name in it (such as an imported VERSION) hides the add-on from Preferences."""
    tree = ast.parse((PKG / "__init__.py").read_text())
    node = next(n for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "bl_info")
    bl_info = ast.literal_eval(node.value)
    assert bl_info["version"] == _version.VERSION


def test_manifest_version_is_the_package_version():
    manifest = tomllib.loads((PKG / "blender_manifest.toml").read_text())
    assert manifest["version"] == _version.__version__
    assert ".".join(map(str, _version.VERSION)) == _version.__version__


@pytest.mark.parametrize("project", [".", "packaging/native_wheel"])
def test_wheels_read_the_version_file(project, tmp_path, monkeypatch):
    folder = ROOT / project
    config = tomllib.loads((folder / "pyproject.toml").read_text())
    assert "version" in config["project"]["dynamic"] and "version" not in config["project"]
    source = config["tool"]["scikit-build"]["metadata"]["version"]["input"]
    assert (folder / source).resolve() == PKG / "_version.py"
    build = pytest.importorskip("scikit_build_core.build", reason="scikit-build-core builds the wheels")
    monkeypatch.chdir(folder)
    info = build.prepare_metadata_for_build_wheel(str(tmp_path))
    metadata = (tmp_path / info / "METADATA").read_text()
    assert f"\nVersion: {_version.__version__}\n" in metadata
