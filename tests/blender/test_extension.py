"""The packaged zip (scripts/package_extension.sh) installs into a clean Blender profile and
works: as an extension in 4.2+ (its wheels installed by Blender, the native module imported
from the installed wheel, not from a module beside the Python files) and as a legacy add-on
in 3.x. Skips where the zip has not been built or ../shared is absent."""
import json
import os
import subprocess
import sys

import pytest

import bpy

from conftest import ROOT
from helpers import blender_env

HERE = ROOT / "tests" / "blender"
ZIPS = sorted((ROOT / "dist").glob("spharm_tools-*-linux_x64.zip"))


@pytest.fixture
def package():
    if not ZIPS:
        pytest.skip("no dist/spharm_tools-*-linux_x64.zip: run scripts/package_extension.sh")
    return ZIPS[-1]


def test_zip_installs_and_runs_the_pipeline(package, data, tmp_path):
    out = tmp_path / "seen.json"
    args = [str(package), str(data / "meshes" / "spot_2930.ply"), str(out)]
    env = dict(blender_env(), BLENDER_USER_RESOURCES=str(tmp_path / "profile"),
               BLENDER_USER_SCRIPTS=str(tmp_path / "profile" / "scripts"),
               BLENDER_USER_CONFIG=str(tmp_path / "profile" / "config"))
    env.pop("PYTHONPATH", None)  # a user's Blender sees no native module of this checkout
    session = str(HERE / "extension_session.py")
    if bpy.app.binary_path:  # inside a Blender binary (Debian's): a new Blender process
        cmd = [bpy.app.binary_path, "-b", "--factory-startup", "--python", session, "--", *args]
    else:
        cmd = [sys.executable, session, *args]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env, cwd=tmp_path)
    assert out.is_file(), run.stdout[-3000:] + run.stderr[-3000:]
    seen = json.loads(out.read_text())
    assert "error" not in seen, seen["error"]
    assert seen["enabled"]
    profile = str(tmp_path / "profile")
    assert seen["package"].startswith(profile), seen["package"]
    # the native module comes from the wheel (spharm_native), installed inside the profile
    assert "spharm_native" in seen["native"] and seen["native"].startswith(profile), seen["native"]
    for step in ("check_mesh", "parameterize", "expand"):
        for who in ("template", "individual"):
            assert seen[f"{step} {who}"] == ["FINISHED"], step
    assert seen["register"] == ["FINISHED"] and seen["landmarks"] == 8
    assert seen["morph"] == ["FINISHED"] and seen["shape_keys"] == ["Basis", "L10"]
