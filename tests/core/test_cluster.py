"""A real Dask cluster on loopback, with faults (issue 25, item 3): `dask scheduler` and two
`dask worker` processes started as separate commands, as the README says, and the cohort
command run against them with --scheduler. Tiny subjects (tiny_cohort); bounded waits."""
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

import spharm_tools.core as sp

import tiny_cohort as tc

distributed = pytest.importorskip("distributed")
pytestmark = pytest.mark.slow  # several Dask processes and subprocess runs (README: development loop)
N = 10
WAIT = 120          # seconds any one step may take before the test fails


def _port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """A scheduler and `workers` worker commands (each its own nanny and one worker process
    with one task thread), started as a user would; stop() kills what is left."""

    def __init__(self, workers=2, worker_args=(), env=None, hosts=None, prefix=None):
        """hosts: the scheduler's address and each worker's (default all 127.0.0.1);
        prefix(k): the command that runs process k (0 the scheduler), e.g. ip netns exec."""
        hosts = hosts or ["127.0.0.1"] * (workers + 1)
        prefix = prefix or (lambda k: [])
        self.port = _port()
        self.address = f"tcp://{hosts[0]}:{self.port}"
        e = tc.env(DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="1", **(env or {}))
        self.scheduler = subprocess.Popen(
            [*prefix(0), "dask", "scheduler", "--host", hosts[0], "--port", str(self.port),
             "--no-dashboard"], env=e, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.workers = [subprocess.Popen(
            [*prefix(k + 1), "dask", "worker", self.address, "--host", hosts[k + 1], "--nthreads", "1",
             "--nworkers", "1", "--no-dashboard", "--name", f"w{k}", "--death-timeout", "60",
             *worker_args],
            env=e, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for k in range(workers)]
        self.client = distributed.Client(self.address, timeout=WAIT)
        self.client.wait_for_workers(workers, timeout=WAIT)

    def pids(self):
        """{worker address: pid of its worker process}."""
        return self.client.run(os.getpid)

    def stop(self):
        try:
            self.client.close(timeout=5)
        except Exception:
            pass
        for p in self.workers + [self.scheduler]:
            if p.poll() is None:
                p.kill()
            p.wait()


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    return tc.make(tmp_path_factory.mktemp("cluster"), N)


MEMORY_LIMIT = "800MB"


@pytest.fixture(scope="module")
def cluster():
    c = Cluster(worker_args=("--memory-limit", MEMORY_LIMIT))
    yield c
    c.stop()


def _run(cohort, out, address, *extra):
    """The cohort command against a scheduler, as a subprocess (its output line by line)."""
    cmd = tc.cli("cohort", cohort.manifest, "--out", out, "--scheduler", address, "--no-progress",
                 *tc.cli_settings(), *extra)
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=tc.env())


def _finish(proc, timeout=WAIT):
    out, _ = proc.communicate(timeout=timeout)
    return proc.returncode, out


@pytest.fixture(scope="module")
def clean(cohort, cluster, tmp_path_factory):
    out = tmp_path_factory.mktemp("clean") / "study"
    code, log = _finish(_run(cohort, out, cluster.address))
    assert code == 0, log
    assert "2 workers" in log
    return out


def _when_processing(client, prefix="subject-"):
    """The address of a worker running a subject task, polled until one is (or WAIT)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < WAIT:
        for w, keys in client.processing().items():
            if any(str(k).startswith(prefix) for k in keys):
                return w
        time.sleep(0.02)
    raise AssertionError("no worker ever ran a subject")


def test_subjects_in_flight_are_bounded(cohort, cluster, clean, tmp_path, monkeypatch):
    """The client submits a window of subjects and the next as one is written (its memory and
    the scheduler's are per submitted task): with a window of 2 on the 2 workers, the
    scheduler never holds more than the window and the batch being written (4) of the 10
    subjects; the study equals the clean run."""
    from spharm_tools.population import engine
    monkeypatch.setattr(engine, "IN_FLIGHT_PER_THREAD", 1)
    monkeypatch.setattr(engine, "MIN_IN_FLIGHT", 1)
    seen = []

    def count(dask_scheduler):
        return sum(1 for k in dask_scheduler.tasks if str(k).startswith("subject-"))

    def log(line):
        if ": done" in line:
            seen.append(cluster.client.run_on_scheduler(count))

    out = tmp_path / "study"
    sp.run_cohort(cohort.manifest, out, scheduler=cluster.address, progress=False, log=log,
                  **tc.SETTINGS)
    assert len(seen) == N and max(seen) <= 4, seen
    tc.same_study(sp.Study(out), sp.Study(clean))


NETNS = ("spt-sched", "spt-w0", "spt-w1")   # the scheduler's host and two workers'


def _ip(*args):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=True)


def _remove_hosts():
    """Kill what runs in the namespaces (a killed nanny leaves its worker process), delete
    them, the veth pairs and the bridge; whatever of them exists."""
    for ns in NETNS:
        pids = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True).stdout
        for pid in map(int, pids.split()):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
    for dev in [f"spt-v{k}" for k in range(len(NETNS))] + ["spt-br"]:
        subprocess.run(["ip", "link", "del", dev], capture_output=True)


@pytest.fixture
def hosts():
    """Three hosts on a private network: a network namespace each, joined by veth pairs to a
    bridge in this one (10.231.0.1); yields their addresses, removes them after."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2's ip")
    _remove_hosts()   # what an interrupted run left
    try:
        _ip("link", "add", "spt-br", "type", "bridge")
    except subprocess.CalledProcessError as e:
        pytest.skip(f"this machine refuses network devices ({e.stderr.strip()})")
    addresses = []
    try:
        _ip("addr", "add", "10.231.0.1/24", "dev", "spt-br")
        _ip("link", "set", "spt-br", "up")
        for k, ns in enumerate(NETNS):
            _ip("netns", "add", ns)
            _ip("link", "add", f"spt-v{k}", "type", "veth", "peer", "name", f"spt-p{k}")
            _ip("link", "set", f"spt-p{k}", "netns", ns)
            _ip("link", "set", f"spt-v{k}", "master", "spt-br", "up")
            for cmd in (("addr", "add", f"10.231.0.{k + 2}/24", "dev", f"spt-p{k}"),
                        ("link", "set", f"spt-p{k}", "up"), ("link", "set", "lo", "up")):
                _ip("netns", "exec", ns, "ip", *cmd)
            addresses.append(f"10.231.0.{k + 2}")
        yield addresses
    finally:
        _remove_hosts()


def test_workers_on_their_own_hosts(cohort, clean, hosts, tmp_path):
    """The scheduler and each worker in a network namespace of its own (separate hosts on a
    private network), the workers writing under a folder of the test (not the system's temporary
    one): the study equals the loopback
    cluster's, so nothing crosses between them but the network."""
    c = Cluster(hosts=hosts, prefix=lambda k: ["ip", "netns", "exec", NETNS[k]],
                worker_args=("--local-directory", str(tmp_path / "worker")))
    try:
        out = tmp_path / "study"
        code, log = _finish(_run(cohort, out, c.address))
        assert code == 0, log
        assert "2 workers" in log and c.address in log
        tc.same_study(sp.Study(out), sp.Study(clean), tol=1e-9)
    finally:
        c.stop()


def test_killed_worker_loses_nothing(cohort, cluster, clean, tmp_path):
    out = tmp_path / "study"
    proc = _run(cohort, out, cluster.address)
    w = _when_processing(cluster.client)
    os.kill(cluster.pids()[w], signal.SIGKILL)
    code, log = _finish(proc)
    assert code == 0, log
    st = sp.Study(out)
    assert len(st.done) == N and sum(p.is_dir() for p in (out / "subjects").iterdir()) == N
    assert len(st.table()["id"]) == N            # stored once each (index)
    tc.same_study(st, sp.Study(clean), tol=1e-9)
    cluster.client.wait_for_workers(2, timeout=WAIT)   # its nanny restarted it


def test_subject_over_the_memory_limit_fails_alone(cohort, cluster, clean, tmp_path):
    """A subject whose landmark file parses into far more than a worker's memory limit: the
    nanny kills the worker each time it runs it; that subject fails with the reason, the
    others finish (and equal the clean run)."""
    hog = tmp_path / "hog.json"
    hog.write_text('{"landmark_vertices": [' + "0," * 80_000_000 + "0]}")
    header, *rows = Path(cohort.manifest).read_text().splitlines()
    m = Path(cohort.manifest).parent / "hog.csv"     # relative mesh paths: beside the cohort's
    m.write_text("\n".join([header + ",landmarks"] + [r + "," for r in rows]
                           + [f"hog,s05.ply,a,1,{hog}"]) + "\n")
    out = tmp_path / "study"
    code, log = _finish(_run(_Manifest(m), out, cluster.address), 3 * WAIT)
    assert code == 1, log
    st = sp.Study(out).status()
    assert sum(v == "done" for v in st.values()) == N
    assert st["hog"].startswith("failed: manifest row 12 (id 'hog'): the worker processes running "
                                "this subject died each time (killed, or over the workers' memory limit")
    a, b = sp.Study(out), sp.Study(clean)
    np.testing.assert_allclose(a.points(), b.points(), rtol=1e-9, atol=1e-9 * np.abs(b.points()).max())
    cluster.client.wait_for_workers(2, timeout=WAIT)


class _Manifest:
    """Another manifest in the shape _run takes (a cohort's .manifest)."""

    def __init__(self, manifest):
        self.manifest = manifest


def test_killed_client_then_rerun_runs_only_the_missing(cohort, cluster, clean, tmp_path):
    out = tmp_path / "study"
    proc = _run(cohort, out, cluster.address)
    seen = 0
    for line in proc.stdout:
        seen += ": done (" in line
        if seen == 3:
            proc.kill()
            break
    proc.wait()
    done = sp.Study(out).done
    assert 3 <= len(done) < N
    code, log = _finish(_run(cohort, out, cluster.address))
    assert code == 0, log
    assert f"({N - len(done)} run now, {len(done)} already done)" in log
    tc.same_study(sp.Study(out), sp.Study(clean), tol=1e-9)


def test_killed_scheduler_clear_error_then_resume(cohort, clean, tmp_path):
    c = Cluster(workers=1)
    out = tmp_path / "study"
    try:
        proc = _run(cohort, out, c.address)
        for line in proc.stdout:
            if ": done (" in line:
                c.scheduler.kill()
                break
        code, log = _finish(proc)
    finally:
        c.stop()
    assert code == 2, log
    assert "lost the Dask scheduler" in log and "run the same command again to resume" in log
    assert "Traceback" not in log
    done = sp.Study(out).done
    assert 1 <= len(done) and set(sp.Study(out).status().values()) <= {"done", "pending"}
    c = Cluster(workers=1)
    try:
        code, log = _finish(_run(cohort, out, c.address))
    finally:
        c.stop()
    assert code == 0, log
    assert f"({N - len(done)} run now, {len(done)} already done)" in log
    tc.same_study(sp.Study(out), sp.Study(clean), tol=1e-9)


def test_dask_jobqueue_local_job_cluster(cohort, clean, tmp_path, monkeypatch):
    """The README's dask-jobqueue recipe: its Slurm job script has the worker command and
    the prologue, and its local job cluster (the same job class, run as local processes)
    runs the study."""
    jq = pytest.importorskip("dask_jobqueue")
    from dask_jobqueue.local import LocalCluster
    opts = dict(cores=2, processes=2, memory="2GB",
                scheduler_options={"host": "127.0.0.1", "dashboard_address": ":0"})
    with jq.SLURMCluster(walltime="02:00:00", job_script_prologue=["export OMP_NUM_THREADS=1"],
                         **opts) as slurm:
        script = slurm.job_script()
    assert "export OMP_NUM_THREADS=1" in script and "--nthreads 1" in script and "--nworkers 2" in script
    # the local job runs its command without a shell: the prologue's variables come from here
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.setenv("PYTHONPATH", str(tc.ROOT / "addon"))
    cluster = LocalCluster(**opts)
    try:
        cluster.scale(jobs=1)
        summ = sp.run_cohort(cohort.manifest, tmp_path / "study", scheduler=cluster.scheduler_address,
                             **tc.SETTINGS)
    finally:
        cluster.close()
    assert len(summ["done"]) == N
    tc.same_study(sp.Study(tmp_path / "study"), sp.Study(clean), tol=1e-9)
