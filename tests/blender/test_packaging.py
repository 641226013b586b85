"""The add-on loads as a legacy add-on (bl_info) in 3.x and as a 4.2+ extension
(blender_manifest.toml, imported as bl_ext.<repo>.spharm_tools): the manifest passes Blender's
own validator and the package imports itself only relatively."""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

import bpy
import spharm_tools

PKG = Path(spharm_tools.__file__).resolve().parent


def test_bl_info_names_the_sidebar():
    assert spharm_tools.bl_info["blender"] <= (3, 4, 0)
    assert "SPHARM" in spharm_tools.bl_info["location"]


def test_manifest_passes_blenders_validator():
    cli = Path(bpy.utils.resource_path('LOCAL')) / "scripts" / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    if not cli.is_file():
        pytest.skip(f"no extension validator in Blender {bpy.app.version_string} (4.2+ has one)")
    run = subprocess.run([sys.executable, str(cli), "validate", str(PKG)], capture_output=True, text=True)
    assert run.returncode == 0 and "Success" in run.stdout, run.stdout + run.stderr


def absolute_imports(tree):
    """Names of absolute `spharm_tools` imports, outside batch.py's `if __package__` switch
    (its script branch, for blender --python batch.py, must be absolute)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "__package__" in ast.unparse(node.test):
            node.orelse = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.split(".")[0] == "spharm_tools")
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("spharm_tools"):
            yield node.module


def test_package_imports_itself_relatively():
    """Absolute `spharm_tools` imports would break under bl_ext.<repo>.spharm_tools."""
    for path in PKG.rglob("*.py"):
        assert not list(absolute_imports(ast.parse(path.read_text()))), path


def test_property_callbacks_keep_no_module_alive():
    """Every bpy.props callback of the add-on holds only the builtins as globals and forwards
    to the function it stands for (properties.detached; bpy 4.2's exit crash, docs/blender.md)."""
    from spharm_tools.blender import population_ui, properties

    seen = 0
    for cls in (properties.SPHARM_Settings, population_ui.SPHARM_PopulationSettings):
        for name, prop in cls.__annotations__.items():
            for key in ("update", "poll"):
                fn = getattr(prop, "keywords", {}).get(key)
                if fn is not None:
                    assert set(fn.__globals__) == {"__builtins__"}, (cls.__name__, name, key)
                    seen += 1
    assert seen == 4  # two pickers' poll, the overlay's and the statistic's update

    class Obj:
        type = 'EMPTY'
    assert properties.detached(properties._is_mesh)(None, Obj()) is False
    Obj.type = 'MESH'
    assert properties.detached(properties._is_mesh)(None, Obj()) is True


@pytest.mark.skipif(bool(bpy.app.binary_path), reason="the bpy module's process exit")
def test_the_process_exits_cleanly_after_register_and_unregister():
    """bpy 4.2.23 segfaulted (139) at exit once a property callback had been registered."""
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import bpy, spharm_tools; "
            "spharm_tools.register(); spharm_tools.unregister()")
    run = subprocess.run([sys.executable, "-c", code, str(PKG.parent)], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, (run.returncode, run.stderr[-2000:])
