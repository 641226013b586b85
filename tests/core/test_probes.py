"""Regression tests of the faults hostile probing found in cohort runs (issue 25, item 5):
one test per fault, on tiny generated cohorts, one worker (in this process) unless said."""
import errno
import os
import shutil
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.errors import SpharmError
from spharm_tools.population import cli, engine
from spharm_tools.population.manifest import MAX_KEY, read_manifest, subject_key
from spharm_tools.population.store import StudyWriter

import tiny_cohort as tc


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    return tc.make(tmp_path_factory.mktemp("probes"), 4)


@pytest.fixture(scope="module")
def clean(cohort, tmp_path_factory):
    out = tmp_path_factory.mktemp("clean") / "study"
    summ = sp.run_cohort(cohort.manifest, out, workers=0, **tc.SETTINGS)
    assert len(summ["done"]) == 4
    return out


def _copy(study, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(study, dst)
    return dst


def _chunk(study, sid="s02", name="points"):
    return Path(study) / "subjects" / subject_key(sid) / name / "c" / "0" / "0"


@pytest.mark.slow  # Dask processes or a whole report
def test_unguarded_script_gets_one_clear_message(cohort, tmp_path):
    """The README's example saved as a script without the __main__ guard: worker processes
    re-import it (spawn); the run stops with the SpharmError naming the guard."""
    script = tmp_path / "unguarded.py"
    script.write_text(textwrap.dedent(f"""
        import spharm_tools.core as sp
        sp.run_cohort({str(cohort.manifest)!r}, {str(tmp_path / 'study')!r}, workers=1,
                      degree=4, level=2, align_degree=4, template="s00")
    """))
    r = subprocess.run([tc.sys.executable, str(script)], capture_output=True, text=True,
                       env=tc.env(), timeout=300, cwd=tmp_path)
    assert r.returncode != 0
    assert "SpharmError: the Dask worker processes could not start" in r.stderr, r.stderr[-3000:]
    assert 'if __name__ == "__main__":' in r.stderr and "workers=0" in r.stderr
    assert not (tmp_path / "study").exists()     # the failed run left no study behind
    guarded = tmp_path / "guarded.py"
    guarded.write_text(textwrap.dedent(f"""
        import spharm_tools.core as sp
        if __name__ == "__main__":
            s = sp.run_cohort({str(cohort.manifest)!r}, {str(tmp_path / 'study')!r}, workers=1,
                              degree=4, level=2, align_degree=4, template="s00")
            assert len(s["done"]) == 4, s
    """))
    r = subprocess.run([tc.sys.executable, str(guarded)], capture_output=True, text=True,
                       env=tc.env(), timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]


def test_lock_refuses_a_second_run(clean, cohort):
    holder = StudyWriter(clean, sp.Study(clean).settings, sp.Study(clean).fingerprint)
    try:
        with pytest.raises(SpharmError, match="another run is writing"):
            sp.run_cohort(cohort.manifest, clean, workers=0, **dict(tc.SETTINGS, degree=5))
    finally:
        holder.close()
    assert sp.Study(clean).degree == tc.SETTINGS["degree"]


def test_existing_folder_is_never_overwritten(cohort, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.txt").write_text("keep")
    with pytest.raises(SpharmError, match="exists and is not a study"):
        sp.run_cohort(cohort.manifest, out, workers=0, **tc.SETTINGS)
    assert sorted(p.name for p in out.iterdir()) == [".lock", "thesis.txt"]


@pytest.mark.parametrize("damage", ["flip", "delete"])
def test_damaged_chunk_is_detected_and_rerun(clean, cohort, tmp_path, damage):
    out = _copy(clean, tmp_path)
    f = _chunk(out)
    if damage == "flip":
        b = bytearray(f.read_bytes())
        b[len(b) // 2] ^= 0x10
        f.write_bytes(bytes(b))
    else:
        f.unlink()
    with pytest.raises(SpharmError, match="stored points of subject 's02' is damaged.*run the same cohort command"):
        sp.Study(out).points()
    logs = []
    summ = sp.run_cohort(cohort.manifest, out, workers=0, log=logs.append, **tc.SETTINGS)
    assert summ["computed"] == ["s02"] and any("s02: stored result damaged" in ln for ln in logs)
    tc.same_study(sp.Study(out), sp.Study(clean), tol=1e-12)


def test_changed_inputs_rerun_that_subject(clean, cohort, tmp_path):
    out = _copy(clean, tmp_path)
    other = tmp_path / "other.ply"
    V, F = sp.load_mesh(Path(cohort.manifest).parent / "s03.ply")
    sp.save_mesh(other, V * 1.5, F)
    text = Path(cohort.manifest).read_text()
    m = Path(cohort.manifest).parent / "changed.csv"
    m.write_text(text.replace("s01.ply", str(other)))
    summ = sp.run_cohort(m, out, workers=0, **tc.SETTINGS)
    assert summ["computed"] == ["s01"]
    # the same path with other contents runs again too
    sp.save_mesh(other, V * 2.0, F)
    summ = sp.run_cohort(m, out, workers=0, **tc.SETTINGS)
    assert summ["computed"] == ["s01"]
    # the stored s01 is now the other mesh's, the rest untouched
    a, b = sp.Study(out).points(), sp.Study(clean).points()
    assert not np.allclose(a[1], b[1], atol=1e-3)
    np.testing.assert_array_equal(np.delete(a, 1, 0), np.delete(b, 1, 0))


def test_sphere_naming_the_mesh_is_refused(cohort, tmp_path):
    m = tmp_path / "m.csv"
    mesh = Path(cohort.manifest).parent / "s00.ply"
    m.write_text(f"id,mesh,sphere\nx,{mesh},{mesh}\n")
    with pytest.raises(SpharmError, match=r"row 2, column sphere \(id 'x'\): names the mesh itself"):
        sp.run_cohort(m, tmp_path / "study", workers=0, **tc.SETTINGS)


@pytest.mark.parametrize("sid", ["a" * (MAX_KEY + 1), "海馬" * 13])
def test_long_ids_refused_by_the_manifest_check(cohort, tmp_path, sid):
    assert len(subject_key(sid)) > MAX_KEY        # CJK: 9 bytes per character once encoded
    m = tmp_path / "m.csv"
    m.write_text(f"id,mesh\n{sid},{Path(cohort.manifest).parent / 's00.ply'}\n", encoding="utf-8")
    with pytest.raises(SpharmError, match="row 2, column id: .*too long"):
        read_manifest(m)
    # the longest id allowed is stored and read back
    ok = "a" * MAX_KEY
    m.write_text(f"id,mesh\n{ok},{Path(cohort.manifest).parent / 's00.ply'}\n")
    summ = sp.run_cohort(m, tmp_path / "study", workers=0, **dict(tc.SETTINGS, template=ok))
    assert summ["done"] == [ok]


def test_bad_method_is_named_and_leaves_no_study(cohort, tmp_path):
    with pytest.raises(SpharmError, match="--expand-method 'nope' is not a method"):
        sp.run_cohort(cohort.manifest, tmp_path / "s", workers=0, **dict(tc.SETTINGS, expand_method="nope"))
    assert not (tmp_path / "s").exists()


def test_failed_template_does_not_bind_the_folder(cohort, tmp_path):
    bad = tmp_path / "hole.ply"
    V, F = tc.blob()
    sp.save_mesh(bad, V, F[2:])
    with pytest.raises(SpharmError, match="template cannot be used"):
        sp.run_cohort(cohort.manifest, tmp_path / "s", workers=0, **dict(tc.SETTINGS, template=str(bad)))
    assert not (tmp_path / "s").exists()
    summ = sp.run_cohort(cohort.manifest, tmp_path / "s", workers=0, **dict(tc.SETTINGS, degree=5))
    assert len(summ["done"]) == 4


@pytest.mark.slow  # Dask processes or a whole report
def test_scheduler_without_workers_times_out(cohort, tmp_path, monkeypatch):
    port = _free_port()
    sched = subprocess.Popen(["dask", "scheduler", "--host", "127.0.0.1", "--port", str(port),
                              "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        monkeypatch.setattr(engine, "WORKER_TIMEOUT", 3)
        monkeypatch.setattr(engine, "CONNECT_TIMEOUT", 20)
        with pytest.raises(SpharmError, match="has no worker after 3 s: start workers with `dask worker"):
            sp.run_cohort(cohort.manifest, tmp_path / "s", scheduler=f"tcp://127.0.0.1:{port}", **tc.SETTINGS)
        assert not (tmp_path / "s").exists()
        monkeypatch.setattr(engine, "CONNECT_TIMEOUT", 2)
        with pytest.raises(SpharmError, match="no Dask scheduler answers at --scheduler"):
            sp.run_cohort(cohort.manifest, tmp_path / "s", scheduler=f"tcp://127.0.0.1:{_free_port()}",
                          **tc.SETTINGS)
    finally:
        sched.kill()
        sched.wait()


def _free_port():
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _exit2(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    return err


def test_clean_messages_exit_2(clean, cohort, tmp_path, capsys):
    m = cohort.manifest
    base = ["cohort", m, "--workers", "0", "--no-progress", *tc.cli_settings()]
    f = tmp_path / "afile"
    f.write_text("x")
    assert "is a file" in _exit2(capsys, *base, "--out", f)
    with pytest.raises(SystemExit) as e:
        cli.main([*map(str, base), "--out", str(tmp_path / "s"), "--workers", "-1"])
    assert e.value.code == 2 and "-1 is outside 0" in capsys.readouterr().err
    assert "not a Dask scheduler address" in _exit2(capsys, *base, "--out", tmp_path / "s",
                                                     "--scheduler", "localhost")
    latin = tmp_path / "latin.csv"
    latin.write_bytes(Path(m).read_text().replace("s00", "s\xe900").encode("latin-1"))
    assert "not UTF-8" in _exit2(capsys, "cohort", latin, "--out", tmp_path / "s", "--workers", "0")
    for bad in (["--seed", "-1"], ["--n-perm", str(10 ** 9)]):
        with pytest.raises(SystemExit) as e:
            cli.main(["report", str(clean), "--out", str(tmp_path / "r"), *bad])
        assert e.value.code == 2 and "outside" in capsys.readouterr().err
    broken = _copy(clean, tmp_path)
    (broken / "zarr.json").write_text("{not json")
    assert "zarr.json) is damaged" in _exit2(capsys, *base, "--out", broken)
    with pytest.raises(SpharmError, match="damaged"):
        sp.Study(broken)


def test_bom_manifest_reads(cohort, tmp_path):
    m = tmp_path / "bom.csv"
    text = Path(cohort.manifest).read_text()
    m.write_bytes("\ufeff".encode() + text.encode())
    assert read_manifest(m, base=Path(cohort.manifest).parent).ids == ["s00", "s01", "s02", "s03"]


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS])
def test_full_or_read_only_disk_keeps_what_is_stored(clean, cohort, tmp_path, monkeypatch, code, capsys):
    out = _copy(clean, tmp_path)
    shutil.rmtree(out / "subjects" / "s03")     # one subject left to run
    before = sorted(p.name for p in (out / "subjects").iterdir())
    real = os.rename

    def refuse(a, b):
        if "subjects" in str(b):
            raise OSError(code, os.strerror(code), str(b))
        return real(a, b)
    monkeypatch.setattr(os, "rename", refuse)
    why = {errno.ENOSPC: "the disk is full", errno.EROFS: "the filesystem is read-only"}[code]
    err = _exit2(capsys, "cohort", cohort.manifest, "--out", out, "--workers", "0", "--no-progress",
                 *tc.cli_settings())
    assert why in err and "run the same command again to resume" in err
    assert sorted(p.name for p in (out / "subjects").iterdir()) == before   # no temporary left
    monkeypatch.setattr(os, "rename", real)
    summ = sp.run_cohort(cohort.manifest, out, workers=0, **tc.SETTINGS)
    assert summ["computed"] == ["s03"]
    tc.same_study(sp.Study(out), sp.Study(clean), tol=1e-12)


def test_index_gives_status_and_table_without_opening_groups(clean, monkeypatch):
    st = sp.Study(clean)
    monkeypatch.setattr(type(st), "_subject", lambda self, sid: pytest.fail("opened a subject group"))
    assert set(st.status().values()) == {"done"}
    assert list(st.table()["id"]) == ["s00", "s01", "s02", "s03"]


def test_points_dask_equals_points(clean):
    st = sp.Study(clean)
    X = st.points_dask(chunk=3)
    assert X.chunks[0] == (3, 1)
    np.testing.assert_array_equal(X.compute(), st.points())


@pytest.mark.slow  # Dask processes or a whole report
def test_report_counts_failed_subjects_and_shows_no_stale_renders(tmp_path):
    from spharm_tools.population.report import make_report
    from spharm_tools.population.report_renders import render_names
    c = tc.make(tmp_path / "c", 8)
    V, F = tc.blob()
    sp.save_mesh(tmp_path / "c" / "hole.ply", V, F[2:])
    with open(c.manifest, "a") as fh:
        fh.write("hole,hole.ply,a,30\n")
    summ = sp.run_cohort(c.manifest, tmp_path / "study", workers=0, **tc.SETTINGS)
    assert list(summ["failed"]) == ["hole"]
    out = tmp_path / "report"
    (out / "renders").mkdir(parents=True)
    stale = out / "renders" / render_names()[0]
    stale.write_bytes(b"an earlier run's render")
    rep = make_report(tmp_path / "study", out, n_perm=20, blender=shutil.which("false"))
    assert rep["subjects"] == 8 and rep["not_done"] == 1
    assert any("1 of 9 subjects of the study are not in this report: 1 failed" in n for n in rep["notes"])
    assert rep["renders"] == [] and not stale.exists()
    assert "1 failed" in (out / "index.html").read_text()


def test_native_thread_count_recorded_per_subject(clean):
    from spharm_tools import _native
    t = sp.Study(clean).table()
    np.testing.assert_array_equal(t["native_threads"], [_native.num_threads()] * 4)


def test_rewritten_subject_keeps_its_input_records(clean, cohort, tmp_path):
    """A subject rewritten from its stored result (the group-wise pass does) keeps the
    records of its input files: the next run has nothing to do."""
    out = _copy(clean, tmp_path)
    st = sp.Study(out)
    res = {k: st.array("s01", k) for k in ("coefficients", "registered", "points")}
    w = StudyWriter(out, st.settings, st.fingerprint)
    try:
        w.write_subject("s01", dict(res, status="done", figures=st.figures("s01")))
    finally:
        w.close()
    summ = sp.run_cohort(cohort.manifest, out, workers=0, **tc.SETTINGS)
    assert summ["computed"] == [] and len(summ["skipped"]) == 4
