"""Cohort studies (issue 10): a generated cohort with a known correspondence through
run_cohort, serially and on a 2-worker Dask LocalCluster; failures, kill and resume, refusal
of other settings, manifest errors, the Study reader."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.errors import SpharmError
from spharm_tools.population import cli, synthetic
from spharm_tools.population.store import subject_key

pytestmark = pytest.mark.slow  # see the development loop in README

ROOT = Path(__file__).resolve().parents[2]
SETTINGS = dict(degree=10, level=3)
N = 8
RECOVERY = 0.3  # median sliding error / deformation (both RMS, synthetic.correspondence_error)


def _base_mesh():
    """A smooth real shape: A01 of SPHARM-MAT's hippocampus cohort at degree 6 on icosphere
    level 4 (2562 vertices) when ../shared is there, else a smooth generated blob (an
    icosphere pushed out by a few harmonics). A01's own mesh is a voxel staircase: its vertex
    normals jump at voxel scale, so a displacement along them would be rough, not smooth."""
    S4, F4 = sp.icosphere(4)
    des = ROOT / ".." / "shared" / "data" / "cohorts" / "spharmmat_hippo" / "des" / "a01_l_hippo_CALD_LSF_des.mat"
    if des.is_file():
        V, F = sp.load_mesh(des)
        return sp.reconstruct(sp.expand(V, sp.parameterize(V, F), 6), S4), F4
    r = 1 + 0.3 * S4[:, 2] ** 2 + 0.15 * S4[:, 0] * S4[:, 1]
    return S4 * r[:, None] * np.array([2.0, 1.0, 0.7]), F4


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    d = tmp_path_factory.mktemp("cohort")
    V, F = _base_mesh()
    coh = synthetic.make_cohort(V, F, d, N, amplitude=0.12, seed=3)
    sp.save_mesh(d / "template.ply", V, F)
    # A broken subject: a hole (two faces removed), which check_mesh refuses.
    sp.save_mesh(d / "broken.ply", V, F[2:])
    with open(coh.manifest, "a") as fh:
        fh.write("broken,broken.ply,b,50\n")
    coh.template = str(d / "template.ply")
    coh.dir = d
    return coh


@pytest.fixture(scope="module")
def serial(cohort):
    out = cohort.dir / "serial"
    summ = sp.run_cohort(cohort.manifest, out, workers=0, template=cohort.template, **SETTINGS)
    return out, summ


def _errors(study, cohort):
    """Per done subject: (sliding error, distance off its true surface, deformation), RMS
    (synthetic.correspondence_error), the template being the base mesh."""
    T = study.template()
    R, c = np.asarray(T["frame_rotation"]), np.asarray(T["frame_center"])
    Y = study.template_points() @ R + c            # the template's points in the base frame
    done = [s for s in study.done if s in cohort.ids]
    return np.array([synthetic.correspondence_error(cohort, cohort.ids.index(s), P @ R + c, Y)
                     for s, P in zip(done, study.points())]).T


def test_correspondence_recovers_known_deformation(serial, cohort):
    out, summ = serial
    st = sp.Study(out)
    assert st.subjects == cohort.ids + ["broken"]
    assert len(st.done) == N and summ["computed"] == st.subjects
    slide, off, size = _errors(st, cohort)
    # without registration the same subjects come out far worse
    none = sp.run_cohort(cohort.manifest, cohort.dir / "none", workers=0, template=cohort.template,
                         register="none", **SETTINGS)
    slide0, _, _ = _errors(sp.Study(none["path"]), cohort)
    assert np.median(slide0) > 3 * np.median(slide), (slide0, slide)
    # issue 27: a build without the refinement is a regression here, not a reason to skip
    # (first-order-ellipsoid alignment alone leaves the map shifts, NOTES section 10)
    assert "refine" in st.settings["landmark_free"], \
        f"this build lacks the correspondence refinement: landmark-free chain {st.settings['landmark_free']}"
    # the deformation is recovered: the points slide on the surface by well under the
    # deformation itself, and lie on the subject's true surface to its expansion's accuracy
    assert np.median(slide / size) < RECOVERY, (slide, size)
    assert np.median(off / size) < RECOVERY, (off, size)


def test_broken_subject_fails_alone_with_reason(serial):
    out, summ = serial
    st = sp.Study(out).status()
    assert list(summ["failed"]) == ["broken"]
    assert st["broken"].startswith("failed: manifest row 10, column mesh (id 'broken')")
    assert "MeshError" in st["broken"]
    assert sum(v == "done" for v in st.values()) == N
    # the exit code says a subject failed; nothing is rerun
    assert cli.main(["cohort", str(Path(out).parent / "manifest.csv"), "--out", str(out),
                     "--degree", "10", "--level", "3", "--workers", "0", "--no-progress",
                     "--template", str(Path(out).parent / "template.ply")]) == 1
    # --retry-failed runs the failed one again (it fails again, alone)
    again = sp.run_cohort(Path(out).parent / "manifest.csv", out, workers=0, retry_failed=True,
                          template=str(Path(out).parent / "template.ply"), **SETTINGS)
    assert again["computed"] == ["broken"] and len(again["skipped"]) == N


def test_study_reader(serial, cohort):
    st = sp.Study(serial[0])
    L, P = SETTINGS["degree"], 642
    C = st.coefficients()
    assert C.shape == (N, (L + 1) ** 2, 3) and C.dtype == np.complex128
    assert st.coefficients(registered=False).shape == C.shape
    Vs, Fs = st.sampling
    assert Vs.shape == (P, 3) and st.points().shape == (N, P, 3)
    np.testing.assert_allclose(np.linalg.norm(Vs, axis=1), 1, atol=1e-12)
    # points are the registered coefficients reconstructed on the sampling (independent check)
    np.testing.assert_allclose(st.points()[2], sp.reconstruct(C[2], Vs), atol=1e-10)
    t = st.table()
    assert list(t["id"]) == st.done
    assert t["age"].dtype == float and list(t["age"]) == [20.0 + i for i in range(N)]
    assert list(t["group"]) == ["a", "b"] * (N // 2)
    assert np.all(t["map_flipped"] == 0) and np.all(t["E_m"] > 0)
    assert st.degree == L and st.settings["level"] == 3
    assert st.template_points().shape == (P, 3)


def test_other_settings_refused(serial, cohort):
    out, _ = serial
    before = sorted(p.name for p in (Path(out) / "subjects").iterdir())
    with pytest.raises(SpharmError, match="new --out"):
        sp.run_cohort(cohort.manifest, out, workers=0, template=cohort.template, degree=12, level=3)
    assert sorted(p.name for p in (Path(out) / "subjects").iterdir()) == before


def _cli(cohort, out):
    """The cohort command, serial, in a subprocess with one native thread (as each of two
    Dask workers on two cores: results are bitwise equal for equal thread counts)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "spharm_tools", "cohort", str(cohort.manifest), "--out", str(out),
           "--workers", "0", "--no-progress", "--template", cohort.template,
           "--degree", str(SETTINGS["degree"]), "--level", str(SETTINGS["level"])]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True)


@pytest.fixture(scope="module")
def killed(cohort):
    """A serial run killed (SIGKILL) after its third subject, then the same command again."""
    out = cohort.dir / "killed"
    proc = _cli(cohort, out)
    seen = 0
    for line in proc.stdout:
        if ": done (" in line:
            seen += 1
            if seen == 3:
                proc.send_signal(signal.SIGKILL)
                break
    proc.wait()
    after_kill = sp.Study(out).status()
    done = [k for k, v in after_kill.items() if v == "done"]
    stamp = {k: (out / "subjects" / subject_key(k) / "zarr.json").stat().st_mtime_ns for k in done}
    rerun = _cli(cohort, out)
    log = rerun.stdout.read()
    rerun.wait()
    return dict(out=out, code=proc.returncode, after_kill=after_kill, done=done, stamp=stamp,
                log=log, rerun_code=rerun.returncode)


def test_kill_mid_run_then_resume(killed):
    out = killed["out"]
    assert killed["code"] == -signal.SIGKILL
    st, done = killed["after_kill"], killed["done"]
    assert 3 <= len(done) < N
    assert all(v in ("done", "pending") for v in st.values())   # nothing half-written
    recomputed = [ln.split(":")[1].strip() for ln in killed["log"].splitlines()
                  if ln.startswith("cohort: ") and (": done (" in ln or ": failed:" in ln)]
    assert sorted(recomputed) == sorted(set(st) - set(done))     # the rest only, counted
    assert f"({len(recomputed)} run now, {len(done)} already done)" in killed["log"]
    assert killed["stamp"] == {k: (out / "subjects" / subject_key(k) / "zarr.json").stat().st_mtime_ns
                               for k in done}
    assert killed["rerun_code"] == 1                             # 'broken' failed
    final = sp.Study(out).status()
    assert sum(v == "done" for v in final.values()) == N and final["broken"].startswith("failed")


def test_dask_run_equals_serial_run(killed, cohort):
    out = cohort.dir / "dask"
    summ = sp.run_cohort(cohort.manifest, out, workers=2, threads=1, template=cohort.template, **SETTINGS)
    a, b = sp.Study(killed["out"]), sp.Study(out)
    assert a.status() == b.status() and sorted(summ["computed"]) == sorted(a.subjects)
    for x, y in ((a.coefficients(), b.coefficients()), (a.coefficients(False), b.coefficients(False)),
                 (a.points(), b.points()), (a.template_points(), b.template_points())):
        # Equal to rounding, not bitwise: BLAS and Eigen kernels may take other SIMD paths
        # for other memory alignments in another process (seen: 3e-13 on values of 26).
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-12 * np.abs(x).max())
    ta, tb = a.table(), b.table()
    for k in ta:
        if k.startswith("seconds"):
            continue
        if ta[k].dtype.kind == "f":
            np.testing.assert_allclose(ta[k], tb[k], rtol=1e-7, atol=1e-12, err_msg=k)
        else:
            np.testing.assert_array_equal(ta[k], tb[k], err_msg=k)


def test_manifest_errors_name_row_and_column(tmp_path, cohort):
    def run(text):
        m = tmp_path / "m.csv"
        m.write_text(text)
        sp.run_cohort(m, tmp_path / "study", workers=0, **SETTINGS)

    mesh = os.path.relpath(cohort.template, tmp_path)
    with pytest.raises(SpharmError, match="row 3, column id: duplicate id 'x'"):
        run(f"id,mesh\nx,{mesh}\nx,{mesh}\n")
    with pytest.raises(SpharmError, match=r"row 2, column mesh \(id 'y'\): no such file 'nope.ply'"):
        run("id,mesh\ny,nope.ply\n")
    with pytest.raises(SpharmError, match="row 1 .*required column.* mesh"):
        run(f"id,surface\nx,{mesh}\n")
    with pytest.raises(SpharmError, match=r"row 2, column landmarks \(id 'x'\): no such file"):
        run(f"id,mesh,landmarks\nx,{mesh},lm.json\n")
    assert not (tmp_path / "study").exists()     # refused before anything is written


def test_landmark_names_differing_from_template_fail_that_subject(tmp_path, cohort):
    V, F = _base_mesh()
    lm = {"LM_01": 0, "LM_02": len(V) // 3, "LM_03": 2 * len(V) // 3, "LM_04": len(V) - 1}
    (tmp_path / "t.json").write_text(json.dumps(lm))
    (tmp_path / "bad.json").write_text(json.dumps({"LM_01": 0, "LM_02": 5, "LM_03": 9, "LM_X": 11}))
    mesh = os.path.relpath(cohort.template, tmp_path)
    (tmp_path / "m.csv").write_text(f"id,mesh,landmarks\nt,{mesh},t.json\nbad,{mesh},bad.json\n")
    summ = sp.run_cohort(tmp_path / "m.csv", tmp_path / "study", workers=0, template="t", **SETTINGS)
    assert summ["done"] == ["t"]
    assert summ["failed"]["bad"].startswith("manifest row 3, column landmarks (id 'bad'): landmark names")
    assert sp.Study(tmp_path / "study").table()["method"][0] == "r-hstps+refine"
