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

The template is prepared once (and stored) before the subjects; rerunning skips done
subjects, `retry_failed` runs failed ones again, other settings are refused (store.py).
Template rule without `template`: up to TEMPLATE_CANDIDATES subjects, evenly spread over
the manifest, are mapped and FOE-normalised at degree min(L, 10) and reconstructed on the
sampling mesh; the template is the candidate nearest (RMS over the sampling points) their
mean shape.
"""
import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import SpharmError
from . import pipeline
from .manifest import Subject, read_manifest
from .store import StudyWriter

TEMPLATE_CANDIDATES = 16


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
    from .. import core as sp
    L = min(settings["degree"], 10)
    try:
        st = pipeline._prepare(subject, settings, L)
        C = sp.align_foe(st["V"], st["S"], L, coefficients=st["C"])
        return sp.reconstruct(C, Vs)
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
        from .. import _native
        log(f"cohort: in this process, {_native.num_threads()} native threads")

    def map_(self, fn, items, *args):
        return [fn(x, *args) for x in items]

    def run(self, fn, items, *args):
        for x in items:
            yield x, fn(x, *args)

    def close(self):
        pass


class _Dask:
    def __init__(self, workers, scheduler, threads, log):
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover
            raise SpharmError("parallel runs need dask[distributed]: pip install 'dask[distributed]' "
                              "(or pass --workers 0 to run in this process)") from None
        self.cluster = None
        # A subject whose worker dies (out of memory) is retried once, then reported failed.
        dask.config.set({"distributed.scheduler.allowed-failures": 1})
        if scheduler:
            self.client = Client(scheduler)
            self.threads = None
        else:
            self.threads = threads or max(1, _cores() // workers)
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        host="127.0.0.1", dashboard_address=":0",
                                        env={"OMP_NUM_THREADS": str(self.threads)},
                                        silence_logs=40)
            self.client = Client(self.cluster)
        n = len(self.client.scheduler_info()["workers"])
        log(f"cohort: dask {self.client.scheduler.address}, {n} workers"
            + (f" x {self.threads} native threads" if self.threads else ""))

    def map_(self, fn, items, *args):
        futs = [self.client.submit(fn, x, *args, pure=False) for x in items]
        return self.client.gather(futs)

    def run(self, fn, items, *args):
        from distributed import as_completed
        # the template and the sampling go to every worker once (a list: scatter maps dicts)
        big = [self.client.scatter([a], broadcast=True)[0] if isinstance(a, (dict, np.ndarray)) else a
               for a in args]
        futs = {self.client.submit(fn, x, *big, pure=False, key=f"subject-{k}-{x.id}"): x
                for k, x in enumerate(items)}
        for fut in as_completed(futs):
            x = futs[fut]
            try:
                yield x, fut.result()
            except Exception as e:  # the worker died (killed, out of memory): this subject fails
                yield x, dict(status=f"failed: manifest row {x.row} (id {x.id!r}): worker lost "
                                     f"({type(e).__name__}: {e}); out of memory?", figures={})

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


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
    (ids already done), pending, seconds. Raises SpharmError for bad input (the manifest
    row and column named) or a study made with other settings; nothing stored is lost.
    """
    t0 = time.perf_counter()
    log = log or (lambda s: print(s, flush=True))
    m = read_manifest(manifest)
    s = pipeline.resolve_settings(**settings)
    s["template"] = _template_setting(s["template"], m)
    writer = StudyWriter(out, s, fingerprint(s))
    writer.write_manifest(m)
    status = {x.id: writer.status(x.id) for x in m.subjects}
    todo = [x for x in m.subjects if status[x.id] == "pending"
            or (retry_failed and status[x.id].startswith("failed"))]
    skipped = [x.id for x in m.subjects if status[x.id] == "done"]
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
        from .store import Study
        template = _read_template(Study(writer.path))
        computed = []
        bar = _bar(len(todo), progress)
        for x, res in ex.run(pipeline.process_subject, todo, template, s, Vs, Fs):
            writer.write_subject(x.id, res)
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
            from .groupwise import run as groupwise
            groupwise(writer, s, Vs, Fs, ex.map_, log)
    finally:
        ex.close()
    return _summary(writer, m, computed, skipped, t0, log)


def _read_template(study):
    from .store import _group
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
    from tqdm import tqdm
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
