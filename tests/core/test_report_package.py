"""The report's page template (population/report_page.html) is package data and must reach
every installed form of the package: the extension zip (staged by scripts/stage_addon.sh,
built by Blender's own builder) and the Python wheel (scikit-build-core's wheel.packages)
carry it, and a report made from the unpacked extension equals the tree's."""
import importlib.util
import json
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

import spharm_tools
import spharm_tools.core as sp
from spharm_tools import _native
from spharm_tools.population import report, report_page
from study_stub import ArrayStudy

ROOT = Path(__file__).resolve().parents[2]
PKG = Path(spharm_tools.__file__).resolve().parent
TEMPLATE = "population/report_page.html"


class SmallStudy(ArrayStudy):
    """10 subjects on icosphere level 1, group b stretched along z."""

    def __init__(self):
        V, F = (np.asarray(a) for a in sp.icosphere(1))
        rng = np.random.default_rng(1)
        X = V + rng.normal(scale=0.05, size=(10, len(V), 3))
        X[5:, :, 2] *= 1.3
        super().__init__(X, {"id": np.array([f"s{i}" for i in range(10)]),
                             "group": np.array(["a"] * 5 + ["b"] * 5)}, F)
        self.sampling = (V, F)

    def __repr__(self):  # the page names the study: no object address
        return "small study"


def write_report(out):
    """The small study's report into out, by whichever spharm_tools this process imports."""
    return report.make_report(SmallStudy(), out, n_perm=20, renders=False)


def blender_builder():
    """Blender's extension builder (blender_ext.py) as the bpy module ships it, or None."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        return None
    found = sorted(Path(spec.submodule_search_locations[0]).glob(
        "*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    return found[-1] if found else None


def stage(dest):
    subprocess.run(["bash", str(ROOT / "scripts" / "stage_addon.sh"), str(dest)], check=True)
    return dest / "spharm_tools"


def extension(tmp_path):
    """The add-on as the extension zip installs it: staged, built by Blender's builder and
    unpacked (without the builder: the staged folder); returns (package folder, zip or None)."""
    pkg = stage(tmp_path / "stage")
    cli = blender_builder()
    if cli is None:
        return pkg, None
    (tmp_path / "built").mkdir()
    subprocess.run([sys.executable, str(cli), "build", "--source-dir", str(pkg), "--output-dir",
                    str(tmp_path / "built"), "--split-platforms"], check=True, capture_output=True)
    (built,) = (tmp_path / "built").glob("spharm_tools-*.zip")
    with zipfile.ZipFile(built) as z:
        z.extractall(tmp_path / "installed" / "spharm_tools")
    return tmp_path / "installed" / "spharm_tools", built


def test_the_page_reads_its_template_beside_its_module():
    assert report_page.TEMPLATE == PKG / TEMPLATE and report_page.TEMPLATE.is_file()


def test_the_extension_zip_carries_the_template(tmp_path):
    pkg, built = extension(tmp_path)
    if built is None:
        pytest.skip("no Blender extension builder (the bpy module of Blender 4.2+ has one)")
    with zipfile.ZipFile(built) as z:
        assert z.read(TEMPLATE) == (PKG / TEMPLATE).read_bytes()
        assert "population/report.py" in z.namelist()


@pytest.mark.slow  # two reports, one in a child process
def test_a_report_from_the_installed_extension_equals_the_trees(tmp_path):
    pkg, _ = extension(tmp_path)
    if Path(_native.__file__).parent == PKG:  # an in-tree build; else the installed wheel's
        shutil.copy2(_native.__file__, pkg)
    code = ("import sys; sys.path[:0] = sys.argv[1:3]; import test_report_package as t; "
            "assert t.report.__file__.startswith(sys.argv[1]), t.report.__file__; "
            "t.write_report(sys.argv[3])")
    run = subprocess.run([sys.executable, "-c", code, str(pkg.parent), str(Path(__file__).parent),
                          str(tmp_path / "installed-report")], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    write_report(tmp_path / "tree-report")
    for name in ("index.html", "report.json"):
        assert ((tmp_path / "installed-report" / name).read_text()
                == (tmp_path / "tree-report" / name).read_text())
    page = (tmp_path / "tree-report" / "index.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<h1>Study small study</h1>" in page
    assert json.loads((tmp_path / "tree-report" / "report.json").read_text())["subjects"] == 10


def test_the_wheel_carries_the_template(monkeypatch):
    """The files scikit-build-core puts into the wheel from pyproject.toml's wheel.packages."""
    pathutil = pytest.importorskip("scikit_build_core.build._pathutil")
    settings = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["scikit-build"]
    wheel = settings.get("wheel", {})
    sdist = settings.get("sdist", {})
    monkeypatch.chdir(ROOT)  # the file walk starts at the project's root
    files = {str(target) for _, target in pathutil.iter_package_files(
        packages={Path(p).name: p for p in wheel["packages"]}, include=sdist.get("include", []),
        src_exclude=sdist.get("exclude", []), target_exclude=wheel.get("exclude", []),
        build_dir=settings.get("build-dir", ""), mode=sdist.get("inclusion-mode", "default"))}
    assert "spharm_tools/population/report.py" in files
    assert f"spharm_tools/{TEMPLATE}" in files
