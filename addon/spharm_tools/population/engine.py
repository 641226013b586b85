"""Running a study: the manifest's subjects through pipeline.process_subject on Dask.

    run_cohort(manifest, out, workers=None, scheduler=None, retry_failed=False, **settings)

Execution (Dask distributed; no scheduler of our own):
  * default: a LocalCluster of `workers` processes (default: one per core) on loopback, one
    task thread each, with OMP_NUM_THREADS = cores // workers in their environment so that
    workers x native threads <= cores;
  * scheduler="tcp://HOST:PORT": an existing cluster (start its workers with
    `--nthreads 1` and OMP_NUM_THREADS set to cores per worker);
  * workers=0: in this process, no Dask (debugging; the same results).
Workers compute and return the arrays; this process (the client) alone writes the store, so
no shared filesystem is needed and each subject's write is one atomic rename (store.py).
Faults: a worker that dies while running a subject makes the scheduler run it elsewhere (the
template reaches workers as a task result, recomputed if lost); a subject whose workers die
each time (allowed-failures, 1 on a local cluster) fails alone; a lost scheduler stops the run
with a SpharmError and nothing recorded as failed; a scheduler that cannot be reached in
CONNECT_TIMEOUT s, or with no worker for WORKER_TIMEOUT s, stops it too. A script that calls
run_cohort without the `if __name__ == "__main__":` guard, or a Python that cannot start
processes, gets a SpharmError saying so (and what to pass instead).

The template is prepared once (and stored) before the subjects; rerunning skips done
subjects, `retry_failed` runs failed ones again, other settings are refused (store.py).
Template rule without `template`: up to TEMPLATE_CANDIDATES subjects, evenly spread over
the manifest, are mapped and FOE-normalised at degree min(L, 10) and reconstructed on the
sampling mesh; the template is the candidate nearest (RMS over the sampling points) their
mean shape.
"""
import hashlib
import itertools
import json
import multiprocessing
import os
import re
import sys
import time
from concurrent.futures import CancelledError
from pathlib import Path

import numpy as np

from .. import _native
from ..errors import SpharmError
from ..expansion import METHODS as EXPAND_METHODS
from ..parameterization import METHODS as PARAM_METHODS
from ..reconstruction import reconstruct
from ..registration import align_foe
from . import pipeline
from .groupwise import run as groupwise
from .manifest import Subject, read_manifest
from .store import Study, StudyWriter, _group, inputs_of

TEMPLATE_CANDIDATES = 16
# Seconds to reach a --scheduler, and for a cluster to have a worker (at the start, and
# again whenever every worker is gone mid-run) before the run stops with a message.
CONNECT_TIMEOUT = 30
WORKER_TIMEOUT = 60
ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc)://[^\s/:]+(:\d+)?$")
# Subjects in flight on a Dask cluster: at most this many per worker thread (and at least
# MIN_IN_FLIGHT), the next submitted as one is written: the client and its scheduler keep
# state per submitted task, so submitting a whole study at once grew the client with the
# study (BENCHMARKS.md, "Study scale").
IN_FLIGHT_PER_THREAD = 4
MIN_IN_FLIGHT = 16


def fingerprint(settings):
    """sha256 of the canonical JSON of the settings that change the results."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()


def _cores():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _template_setting(template, manifest):
    """The template as stored in the settings: a manifest id, an absolute mesh path, or
    None for the rule."""
    if template is None:
        return None
    t = str(template)
    if t in manifest.ids:
        return t
    p = Path(t)
    if p.is_file():
        return str(p.resolve())
    raise SpharmError(f"--template {t!r} is neither an id of {manifest.path} nor a mesh file")


def _template_subject(spec, manifest):
    for s in manifest.subjects:
        if s.id == spec:
            return s
    return Subject(id=Path(spec).stem, row=0, mesh=spec, label=f"--template {spec}")


def _candidate(subject, settings, Vs):
    """FOE-normalised low-degree shape of one candidate on the sampling points, or None."""
    L = min(settings["degree"], 10)
    try:
        st = pipeline._prepare(subject, settings, L)
        C = align_foe(st["V"], st["S"], L, coefficients=st["C"])
        return reconstruct(C, Vs)
    except Exception:  # a bad candidate is simply not a template
        return None


def choose_template(subjects, settings, Vs, mapper):
    """The documented rule (module docstring): the candidate nearest the candidates' mean."""
    step = max(1, int(np.ceil(len(subjects) / TEMPLATE_CANDIDATES)))
    cands = subjects[::step][:TEMPLATE_CANDIDATES]
    shapes = mapper(_candidate, cands, settings, Vs)
    ok = [(s, X) for s, X in zip(cands, shapes) if X is not None]
    if not ok:
        raise SpharmError("no template candidate could be mapped (every candidate mesh failed); "
                          "pass --template ID or a mesh file")
    X = np.stack([x for _, x in ok])
    d = np.sqrt(((X - X.mean(axis=0)) ** 2).sum(axis=2).mean(axis=1))
    return ok[int(np.argmin(d))][0]


class _Serial:
    """workers=0: the same interface as the Dask client, in this process."""

    def __init__(self, log):
        log(f"cohort: in this process, {_native.num_threads()} native threads")

    def map_(self, fn, items, *args):
        return [fn(x, *args) for x in items]

    def run(self, fn, items, *args):
        for x in items:
            yield x, fn(x, *args)

    def close(self):
        pass


def _no_processes(why):
    """The SpharmError for a run whose worker processes cannot start."""
    return SpharmError(
        f"the Dask worker processes could not start ({why}). Each worker process imports the "
        "calling script again: a script that calls run_cohort must do it under "
        "`if __name__ == \"__main__\":` (see the README's example). Where processes cannot be "
        "started at all (Blender's Python, some notebooks or sandboxes), pass workers=0 "
        "(--workers 0) to run in this process, or scheduler=\"tcp://HOST:PORT\" (--scheduler) "
        "for a cluster started with `dask scheduler` and `dask worker`")


def _spawned_import():
    """Whether this is a new process importing the calling script while it starts
    (multiprocessing's spawn sets _inheriting then; a guarded script never calls run_cohort
    there). The same test multiprocessing makes before refusing to start a process."""
    return bool(getattr(multiprocessing.current_process(), "_inheriting", False))


class _Dask:
    def __init__(self, workers, scheduler, threads, log):
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover
            raise SpharmError("parallel runs need dask[distributed]: pip install 'dask[distributed]' "
                              "(or pass --workers 0 to run in this process)") from None
        self.cluster = None
        self.client = None
        # A subject whose worker dies (killed, over its memory limit) is retried once on
        # another worker, then reported failed.
        dask.config.set({"distributed.scheduler.allowed-failures": 1})
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError) as e:
                raise SpharmError(f"no Dask scheduler answers at --scheduler {scheduler} within "
                                  f"{CONNECT_TIMEOUT} s ({type(e).__name__}); start it with "
                                  "`dask scheduler` (README) or check the address") from None
            self.threads = None
        else:
            self.threads = threads or max(1, _cores() // workers)
            try:
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                            host="127.0.0.1", dashboard_address=":0",
                                            env={"OMP_NUM_THREADS": str(self.threads)},
                                            silence_logs=50)
            except Exception as e:  # Nanny failed to start, or a process could not be made
                raise _no_processes(f"{type(e).__name__}: {e}") from None
            self.client = Client(self.cluster)
        self._wait_for_workers(scheduler)
        n = len(self.client.scheduler_info()["workers"])
        log(f"cohort: dask {self.client.scheduler.address}, {n} workers"
            + (f" x {self.threads} native threads" if self.threads else ""))

    def _wait_for_workers(self, scheduler):
        try:
            self.client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
        except TimeoutError:
            self.close()
            raise SpharmError(f"the Dask scheduler {scheduler or 'of this run'} has no worker after "
                              f"{WORKER_TIMEOUT} s: start workers with `dask worker {scheduler or 'ADDRESS'} "
                              "--nthreads 1` (README), or run without --scheduler") from None

    def _lost(self, e):
        """The SpharmError when the scheduler is gone (nothing is recorded as failed)."""
        why = str(e).splitlines()[0] if str(e) else ""
        return SpharmError(f"lost the Dask scheduler {self.client.scheduler.address} "
                           f"({type(e).__name__}: {why}); every subject stored so far is kept: restart "
                           "the scheduler and its workers and run the same command again to resume")

    def map_(self, fn, items, *args):
        futs = [self.client.submit(fn, x, *args, pure=False) for x in items]
        return self.client.gather(futs)

    def _threads(self):
        """Worker threads the scheduler knows now (at least 1)."""
        return max(1, sum(w.get("nthreads", 1) for w in self.client.scheduler_info()["workers"].values()))

    def _memory_limit(self):
        try:
            limits = {w.get("memory_limit") for w in self.client.scheduler_info()["workers"].values()}
        except Exception:  # the scheduler is gone as well: say what we know
            limits = set()
        limits = sorted(v for v in limits if v)
        return (f"the workers' memory limit ({', '.join(f'{v / 2 ** 20:.0f} MiB' for v in limits)})"
                if limits else "its memory")

    def run(self, fn, items, *args):
        from distributed import wait  # dask[distributed] is optional (workers=0 runs without it)
        from distributed.scheduler import KilledWorker
        # The template and the sampling reach the workers as the result of a task (not
        # scattered data): a worker killed while holding them makes the scheduler compute
        # them again elsewhere, where scattered data would be lost with it.
        big = [self.client.submit(_identity, a, pure=False) if isinstance(a, (dict, np.ndarray)) else a
               for a in args]
        todo, futs, pending, idle_since = iter(enumerate(items)), {}, set(), None
        remaining = len(items)
        while True:
            window = max(MIN_IN_FLIGHT, IN_FLIGHT_PER_THREAD * self._threads())
            for k, x in itertools.islice(todo, max(0, window - len(pending))):
                fut = self.client.submit(fn, x, *big, pure=False, key=f"subject-{k}-{x.id}")
                futs[fut] = x
                pending.add(fut)
            if not pending:
                break
            try:
                done, pending = wait(pending, timeout=5, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            except CancelledError as e:   # FuturesCancelledError: scheduler-connection-lost
                raise self._lost(e) from None
            if self.client.status not in ("running", "connecting"):
                raise self._lost(RuntimeError(f"client {self.client.status}"))
            if not done:
                n = len(self.client.scheduler_info().get("workers", {}))
                idle_since = None if n else (idle_since or time.monotonic())
                if idle_since and time.monotonic() - idle_since > WORKER_TIMEOUT:
                    raise SpharmError(f"every Dask worker is gone for {WORKER_TIMEOUT} s; "
                                      f"{remaining} subjects not run (kept pending): start "
                                      "workers again and run the same command to resume")
                continue
            for fut in done:
                x = futs.pop(fut)   # the last reference: the worker then frees the result
                remaining -= 1
                try:
                    yield x, fut.result()
                except KilledWorker as e:  # its workers died running it: this subject fails
                    yield x, dict(status=f"failed: manifest row {x.row} (id {x.id!r}): the worker "
                                         "processes running this subject died each time (killed, "
                                         f"or over {self._memory_limit()}: see the workers' logs) "
                                         f"({type(e).__name__})", figures={})
                except Exception as e:
                    if self.client.status != "running" or fut.status == "cancelled":
                        raise self._lost(e) from None
                    raise

    def close(self):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _identity(x):
    return x


def _process(subject, *args):
    """pipeline.process_subject, plus the records of the input files it read."""
    res = pipeline.process_subject(subject, *args)
    # the one setting the results depend on beyond the study's (README: reproducibility)
    res.setdefault("figures", {})["native_threads"] = _native.num_threads()
    try:
        res["inputs"] = inputs_of(subject)
    except OSError:  # the file went away: nothing to compare with later, it runs again
        res["inputs"] = {}
    return res


def _check_execution(workers, scheduler, threads):
    for name, v, low in (("workers", workers, 0), ("threads", threads, 1)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low):
            raise SpharmError(f"--{name} must be an integer >= {low}, got {v!r}")
    if scheduler is not None and not ADDRESS.match(str(scheduler)):
        raise SpharmError(f"--scheduler {scheduler!r} is not a Dask scheduler address: give "
                          "tcp://HOST:PORT (as `dask scheduler` prints it)")


def _check_methods(s):
    """Method names, checked before the study is made (a bad one would fail every subject)."""
    for k, allowed in (("expand_method", EXPAND_METHODS), ("param_method", PARAM_METHODS)):
        if s[k] is not None and s[k] not in allowed:
            raise SpharmError(f"--{k.replace('_', '-')} {s[k]!r} is not a method: choose one of "
                              f"{', '.join(allowed)}")


def run_cohort(manifest, out, *, workers=None, scheduler=None, retry_failed=False, threads=None,
               progress=None, log=None, **settings):
    """Run the study of the manifest CSV into the folder out (created or resumed).

    settings: degree, level, param_method, expand_method, register, landmark_method,
    landmark_free, template (defaults: pipeline.DEFAULTS; template: a manifest id or a mesh
    file, None for the rule in this module's docstring).
    workers: local worker processes (default one per core; 0 = in this process);
    scheduler: address of an existing Dask scheduler (workers is then ignored);
    threads: native OpenMP threads per local worker (default cores // workers; workers=0
    uses this process's, set by OMP_NUM_THREADS before it starts). Results agree to
    rounding for equal thread counts only: parameterize rounds differently with other counts
    (visibly, in the map and in the coefficients after the whole pipeline);
    retry_failed: run the failed subjects again; progress: show a tqdm bar (default: when
    stderr is a terminal); log: callable(str) for the per-subject lines (default print).
    Returns a summary dict: done, failed ({id: reason}), computed (ids run now), skipped
    (ids already done), pending, seconds. Subjects whose input files changed, or whose
    stored chunks are damaged, run again. Raises SpharmError for bad input (the manifest
    row and column named), a study made with other settings or being written by another
    run, a full or read-only disk, a lost or unreachable scheduler, or worker processes
    that cannot start; nothing stored is lost.
    """
    if _spawned_import():
        # a worker process importing an unguarded script: one line here, the full message
        # in the calling process (_no_processes)
        raise SystemExit("spharm-tools: run_cohort called while a worker process imports the "
                         "script: put the call under `if __name__ == \"__main__\":`")
    t0 = time.perf_counter()
    log = log or (lambda s: print(s, flush=True))
    _check_execution(workers, scheduler, threads)
    m = read_manifest(manifest)
    s = pipeline.resolve_settings(**settings)
    _check_methods(s)
    s["template"] = _template_setting(s["template"], m)
    writer = StudyWriter(out, s, fingerprint(s))
    try:
        return _run(writer, m, s, workers, scheduler, retry_failed, threads, progress, log, t0)
    except BaseException:
        writer.discard()
        raise
    finally:
        writer.close()


def _run(writer, m, s, workers, scheduler, retry_failed, threads, progress, log, t0):
    writer.write_manifest(m)
    for k, why in writer.damaged.items():
        log(f"cohort: {k}: stored result damaged ({why}), it runs again")
    status = {x.id: writer.status(x.id) for x in m.subjects}
    changed = {x.id for x in m.subjects if status[x.id] != "pending" and writer.changed(x)}
    for k in changed:
        log(f"cohort: {k}: its input files changed since it ran, it runs again")
    todo = [x for x in m.subjects if status[x.id] == "pending" or x.id in changed
            or (retry_failed and status[x.id].startswith("failed"))]
    skipped = [x.id for x in m.subjects if status[x.id] == "done" and x.id not in changed]
    if workers is None:
        workers = _cores()
    if not todo:
        log(f"cohort: nothing to run ({len(skipped)} done"
            + ("" if retry_failed else ", failed ones need --retry-failed") + ")")
        return _summary(writer, m, [], skipped, t0, log)
    ex = (_Serial(log) if (workers == 0 and not scheduler)
          else _Dask(min(workers, len(todo)) or 1, scheduler, threads, log))
    try:
        Vs, Fs = pipeline.sampling_mesh(s["level"])
        if not writer.has_template():
            if s["template"] is None:
                tsub = choose_template(m.subjects, s, Vs, ex.map_)
                log(f"cohort: template {tsub.id!r} (nearest the mean of the FOE-aligned candidates)")
            else:
                tsub = _template_subject(s["template"], m)
            template = ex.map_(pipeline.prepare_template, [tsub], s, Vs)[0]
            writer.write_template(template, Vs, Fs, s["level"])
        template = _read_template(Study(writer.path))
        computed = []
        bar = _bar(len(todo), progress)
        for x, res in ex.run(_process, todo, template, s, Vs, Fs):
            writer.write_subject(x.id, res, res.get("inputs"))
            computed.append(x.id)
            f = res.get("figures", {})
            line = (f"cohort: {x.id}: {res['status']}" +
                    (f" ({f.get('method')}, E_m {f.get('E_m', float('nan')):.3g}, "
                     f"{f.get('seconds', 0):.1f} s)" if res["status"] == "done" else ""))
            if bar:
                bar.write(line)
                bar.update(1)
            else:
                log(line)
        if bar:
            bar.close()
        if s["groupwise"] and computed:
            groupwise(writer, s, Vs, Fs, ex.map_, log)
    finally:
        ex.close()
    return _summary(writer, m, computed, skipped, t0, log)


def _read_template(study):
    g = _group(Path(study.path) / "template", "r")
    t = {k: g[k][...] for k in ("coefficients", "points", "landmarks_sphere", "landmarks_xyz") if k in g}
    t.update(g.attrs.asdict())
    t["landmark_names"] = list(t.get("landmark_names") or []) or None
    return t


def _bar(n, progress):
    if progress is None:
        progress = sys.stderr.isatty()
    if not progress:
        return None
    from tqdm import tqdm  # only for a progress bar (a terminal)
    return tqdm(total=n, unit="subject", desc="cohort")


def _summary(writer, m, computed, skipped, t0, log):
    st = {x.id: writer.status(x.id) for x in m.subjects}
    failed = {k: v[len("failed: "):] for k, v in st.items() if v.startswith("failed")}
    done = [k for k, v in st.items() if v == "done"]
    pending = [k for k, v in st.items() if v == "pending"]
    summ = dict(done=done, failed=failed, pending=pending, computed=computed, skipped=skipped,
                seconds=time.perf_counter() - t0, path=str(writer.path))
    log(f"cohort: {len(done)} done, {len(failed)} failed, {len(pending)} pending "
        f"({len(computed)} run now, {len(skipped)} already done) in {summ['seconds']:.1f} s")
    for k, v in failed.items():
        log(f"cohort: FAILED {k}: {v}")
    return summ
