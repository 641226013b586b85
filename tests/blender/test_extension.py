"""The packaged zip (scripts/package_extension.sh) installs into a clean Blender profile and
works: as an extension in 4.2+ (its wheels installed by Blender, the native module imported
from the installed wheel, not from a module beside the Python files) and as a legacy add-on
in 3.x. Skips where the zip has not been built or ../shared is absent."""
import json
import re
import subprocess
import sys
import zipfile

from pathlib import Path

import pytest

import bpy
from spharm_tools import _load_native

from conftest import ROOT
from helpers import blender_env

HERE = ROOT / "tests" / "blender"
ZIPS = sorted((ROOT / "dist").glob("spharm_tools-*-linux_x64.zip"))


@pytest.fixture
def package():
    if not ZIPS:
        pytest.skip("no dist/spharm_tools-*-linux_x64.zip: run scripts/package_extension.sh")
    return ZIPS[-1]


def session(package, mesh, tmp_path):
    """What extension_session.py saw installing `package` into a fresh profile in tmp_path."""
    out = tmp_path / "seen.json"
    args = [str(package), str(mesh), str(out)]
    env = dict(blender_env(), BLENDER_USER_RESOURCES=str(tmp_path / "profile"),
               BLENDER_USER_SCRIPTS=str(tmp_path / "profile" / "scripts"),
               BLENDER_USER_CONFIG=str(tmp_path / "profile" / "config"))
    env.pop("PYTHONPATH", None)  # a user's Blender sees no native module of this checkout
    script = str(HERE / "extension_session.py")
    if bpy.app.binary_path:  # inside a Blender binary (Debian's): a new Blender process
        cmd = [bpy.app.binary_path, "-b", "--factory-startup", "--python", script, "--", *args]
    else:
        cmd = [sys.executable, script, *args]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env, cwd=tmp_path)
    assert out.is_file(), run.stdout[-3000:] + run.stderr[-3000:]
    seen = json.loads(out.read_text())
    assert "error" not in seen, seen["error"]
    return seen


def test_zip_installs_and_runs_the_pipeline(package, data, tmp_path):
    seen = session(package, data / "meshes" / "spot_2930.ply", tmp_path)
    assert "enable_error" not in seen, seen["enable_error"]
    assert seen["enabled"]
    profile = str(tmp_path / "profile")
    assert seen["package"].startswith(profile), seen["package"]
    # the native module comes from the wheel (spharm_native), installed inside the profile, at
    # the best level this CPU runs
    assert "spharm_native" in seen["native"] and seen["native"].startswith(profile), seen["native"]
    best = _load_native.choose_level(list(_load_native.ISA_FLAGS), _load_native.cpu_flags())
    assert seen["isa"] == f"x86-64-{best}" and Path(seen["native"]).parent.name == best, seen
    for step in ("check_mesh", "parameterize", "expand"):
        for who in ("template", "individual"):
            assert seen[f"{step} {who}"] == ["FINISHED"], step
    assert seen["register"] == ["FINISHED"] and seen["landmarks"] == 8
    assert seen["morph"] == ["FINISHED"] and seen["shape_keys"] == ["Basis", "L10"]


def without_own_python(package, folder):
    """A copy of the zip whose native wheel for the running Python is gone (from the files and
    the manifest's wheel lists): the package a user of another Blender would have."""
    tag = "cp%d%d" % sys.version_info[:2]
    out = folder / package.name
    with zipfile.ZipFile(package) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        gone = [n for n in zin.namelist() if re.search(rf"/spharm_native-[^/]*-{tag}-[^/]*\.whl$", n)]
        assert len(gone) == 1, zin.namelist()
        wheel = "./wheels/" + gone[0].rsplit("/", 1)[1]
        for info in zin.infolist():
            if info.filename in gone:
                continue
            data = zin.read(info)
            if info.filename.endswith("blender_manifest.toml"):
                text = re.sub(rf'\s*"{re.escape(wheel)}",?', "", data.decode())
                assert wheel not in text
                data = text.encode()
            zout.writestr(info, data)
    return out


def test_zip_without_this_python_is_refused_naming_both(package, tmp_path):
    seen = session(without_own_python(package, tmp_path), "-", tmp_path)
    assert not seen["enabled"]
    own = "%d.%d" % sys.version_info[:2]
    other = "3.13" if own == "3.11" else "3.11"
    # Blender 4.2+ refuses it itself ("This Python version (3.11) isn't compatible with
    # (3.13)", from the wheels' tags), 3.x through _load_native's ImportError
    message = seen["enable_error"]
    assert re.search(rf"\b{own}\b", message) and re.search(rf"\b{other}\b", message), message
