"""Runtime dispatch of the packaged native module: the wheel holds it once per x86-64 level
(v2/, v3/, v4/) and the loader (spharm_tools/_load_native.py) imports the best this CPU runs,
or the level SPHARM_ISA names. The levels must give the same results (to rounding) on a
small case. The packaged module is taken from the zip (scripts/package_extension.sh)."""
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT
from spharm_tools import _load_native as ln

V2 = ln.ISA_FLAGS["v2"]
V3 = V2 | ln.ISA_FLAGS["v3"]
V4 = V3 | ln.ISA_FLAGS["v4"]
ALL = ["v2", "v3", "v4"]


def test_the_best_level_the_cpu_runs_is_chosen():
    # v4 is loaded only when asked for (measured no faster than v3: AUTO_LEVELS)
    assert ln.choose_level(ALL, V4 | {"sse2", "vaes"}) == "v3"
    assert ln.choose_level(ALL, V3) == "v3"          # an AVX2 CPU without AVX-512
    assert ln.choose_level(ALL, V2) == "v2"
    assert ln.choose_level(ALL, V3 - {"fma"}) == "v2"
    assert ln.choose_level(["v2", "v4"], V4) == "v2"  # a wheel of the baseline and v4 only
    assert ln.choose_level(["v3", "v4"], V2) == "v3"  # whatever its baseline is
    # the baseline loads whatever the flags say (unreadable /proc/cpuinfo: no flags)
    assert ln.choose_level(ALL, set()) == "v2"


def test_a_forced_level_is_taken_or_refused_naming_what_is_missing():
    assert ln.choose_level(ALL, V4, forced="v2") == "v2"
    assert ln.choose_level(ALL, V4, forced="v4") == "v4"
    with pytest.raises(ln.IsaError, match=r"SPHARM_ISA=v4: this CPU lacks avx512bw.*runs the levels v2, v3"):
        ln.choose_level(ALL, V4 - {"avx512bw"}, forced="v4")
    with pytest.raises(ln.IsaError, match=r"SPHARM_ISA=avx512: the native module has the levels v2, v3, v4"):
        ln.choose_level(ALL, V4, forced="avx512")


def test_cpu_flags_are_read_from_cpuinfo(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse4_2 avx2\nbugs\t\t: spectre_v1\n\n"
                    "processor\t: 1\nflags\t\t: fpu sse4_2 avx2\n")
    assert ln.cpu_flags(info) == {"fpu", "sse4_2", "avx2"}
    assert ln.cpu_flags(tmp_path / "absent") == set()


# What a process importing the packaged module loaded, and its results on a small case: its
# own sphere map, and the expansion and reconstruction of a given map (argv: sys.path
# entries, mesh, map .npy or "-", output .npz).
CHILD = r"""
import json, sys
import numpy as np
sys.path[:0] = sys.argv[1].split(":")
import spharm_tools, spharm_tools.core as sp
from spharm_tools import _native
V, F = sp.load_mesh(sys.argv[2])
S = sp.parameterize(V, F)
S0 = S if sys.argv[3] == "-" else np.load(sys.argv[3])
C = sp.expand(V, S0, 12)
R = sp.reconstruct(C, sp.icosphere(3)[0])
q = sp.parameterization_quality(V, F, S)
np.savez(sys.argv[4], S=S, C=C, R=R, quality=[q["flipped"], q["adc_avg"], q["ldc_avg"]])
print(json.dumps({"isa": spharm_tools.native_isa(), "file": _native.__file__}))
"""


@pytest.fixture(scope="module")
def packaged(tmp_path_factory):
    """sys.path entries importing spharm_tools with the zip's native wheel for this Python (a
    copy of the package without the in-tree module), and the levels that wheel holds."""
    if not Path(sys.executable).name.startswith("python"):
        pytest.skip(f"{sys.executable} is not a Python to start the levels' processes with")
    zips = sorted((ROOT / "dist").glob("spharm_tools-*-linux_x64.zip"))
    if not zips:
        pytest.skip("no dist/spharm_tools-*-linux_x64.zip: run scripts/package_extension.sh")
    tmp = tmp_path_factory.mktemp("packaged")
    with zipfile.ZipFile(zips[-1]) as z:
        tag = ln.python_tag()
        wheel = [n for n in z.namelist() if f"/spharm_native-" in n and f"-{tag}-" in n]
        assert len(wheel) == 1, z.namelist()
        (tmp / "wheel.whl").write_bytes(z.read(wheel[0]))
    with zipfile.ZipFile(tmp / "wheel.whl") as z:
        z.extractall(tmp / "site")
    shutil.copytree(ROOT / "addon" / "spharm_tools", tmp / "pkg" / "spharm_tools",
                    ignore=shutil.ignore_patterns("*.so", "__pycache__", "_wheels"))
    levels = ln.wheel_levels(tmp / "site" / "spharm_native")
    return f"{tmp / 'site'}:{tmp / 'pkg'}", levels, tmp


def run_level(packaged, data, forced, sphere="-"):
    path, _, tmp = packaged
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if forced:
        env["SPHARM_ISA"] = forced
    out = tmp / f"{forced or 'best'}.npz"
    run = subprocess.run([sys.executable, "-c", CHILD, path, str(data / "meshes" / "spot_2930.ply"),
                          str(sphere), str(out)], capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.splitlines()[-1]), dict(np.load(out))


def test_the_wheel_holds_every_level(packaged):
    """Every level packaging/native_wheel/pyproject.toml lists, for this Python."""
    import tomllib

    with open(ROOT / "packaging" / "native_wheel" / "pyproject.toml", "rb") as f:
        listed = tomllib.load(f)["tool"]["scikit-build"]["cmake"]["define"]["SPHARM_ISA_LEVELS"]
    assert packaged[1] == [a.removeprefix("x86-64-") for a in listed.split(";")]


def test_the_best_level_loads_unless_one_is_forced(packaged, data):
    best = ln.choose_level(packaged[1], ln.cpu_flags())
    seen, _ = run_level(packaged, data, None)
    assert seen["isa"] == f"x86-64-{best}"
    assert Path(seen["file"]).parent.name == best and Path(seen["file"]).parent.parent.name == "spharm_native"
    for level in [v for v in packaged[1] if not ln.missing_flags(v, ln.cpu_flags())]:
        seen, _ = run_level(packaged, data, level)
        assert seen["isa"] == f"x86-64-{level}" and Path(seen["file"]).parent.name == level


def test_the_levels_agree(packaged, data, tmp_path):
    """Each level the CPU runs, on spot_2930: the expansion (degree 12) and reconstruction of
    one given map agree with v2's to 1e-9 relative (measured: 1e-13). Each level's own map is
    fold-free with ADC and LDC averages within 1e-3 relative of v2's (measured: 1.4e-4): the
    map is an iterative optimisation that FMA and vector widths steer along another path of
    rounding (its points differ by up to 0.06 rad), to an equally good map."""
    runs = [v for v in packaged[1] if not ln.missing_flags(v, ln.cpu_flags())]
    if len(runs) < 2:
        pytest.skip("this CPU runs v2 only: no other level to compare")
    _, ref = run_level(packaged, data, "v2")
    np.save(tmp_path / "S.npy", ref["S"])
    _, ref = run_level(packaged, data, "v2", tmp_path / "S.npy")
    for level in runs[1:]:
        seen, got = run_level(packaged, data, level, tmp_path / "S.npy")
        assert seen["isa"] == f"x86-64-{level}"
        for key in ("C", "R"):
            assert np.abs(got[key] - ref[key]).max() <= 1e-9 * np.abs(ref[key]).max(), (level, key)
        assert got["quality"][0] == 0, level
        assert np.allclose(got["quality"][1:], ref["quality"][1:], rtol=1e-3, atol=0), (level, got["quality"])
