"""The interactive path (worker thread, modal handler, Esc cancels) in Debian's Blender with its
real UI under Xvfb. Run once, from the bpy-module session (it starts its own Blender)."""
import json
import shutil
import subprocess

import pytest

import bpy

from conftest import ROOT
from helpers import blender_env

pytestmark = [
    pytest.mark.slow,  # see the development loop in README
    pytest.mark.skipif(shutil.which("blender") is None or shutil.which("xvfb-run") is None,
                       reason="needs Debian's blender and xvfb-run"),
    pytest.mark.skipif(bool(bpy.app.binary_path), reason="run from the bpy-module session only"),
]


def test_expand_runs_in_the_background_and_esc_cancels(tmp_path):
    empty = tmp_path / "empty.blend"  # a file on the command line keeps the splash away
    subprocess.run(["blender", "-b", "--factory-startup", "--python-expr",
                    f"import bpy; bpy.ops.wm.read_homefile(use_empty=True); "
                    f"bpy.ops.wm.save_as_mainfile(filepath={str(empty)!r})"],
                   check=True, capture_output=True, timeout=120, env=blender_env())
    out = tmp_path / "seen.json"
    run = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x800x24", "blender",
                          "--enable-event-simulate", str(empty), "--python",
                          str(ROOT / "tests" / "blender" / "ui_session.py"), "--", str(out)],
                         capture_output=True, text=True, timeout=300, env=blender_env())
    assert out.is_file(), run.stdout[-2000:] + run.stderr[-2000:]
    seen = json.loads(out.read_text())
    assert "error" not in seen, seen.get("error")
    assert seen["invoke"] == ["RUNNING_MODAL"] and seen["running_after_invoke"] == "Expand"
    assert seen["degree_after_finish"] == 10
    assert seen["degree_after_cancel"] == 10  # cancelled: the earlier result stays
