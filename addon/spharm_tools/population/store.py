"""The study store (a zarr v3 hierarchy in one folder) and its reader, ``Study``.

Layout of STUDY/ (every group is a zarr v3 group; arrays are small, one chunk each):
  zarr.json        root attributes: format, spharm_tools_version, settings, fingerprint
  manifest.csv     a copy of the manifest of the latest run (subjects in its order; its
                   relative paths are relative to the root attribute manifest_folder)
  sampling/        vertices (P, 3) float64 and faces (Fs, 3) int32: the common sampling mesh
  template/        coefficients ((L+1)^2, 3) complex128 in the template's frame, points (P, 3),
                   attributes: source (subject id or mesh file), landmark names, figures,
                   frame_rotation R, frame_center c: the template's frame is its first-order
                   ellipsoid's, x' = R (x - c) for x in the template mesh as loaded
  subjects/<key>/  one group per subject that ran (key: the id, percent-encoded):
                   attributes id, status ("done" or "failed: reason"), figures (dict of
                   numbers: map quality, registration costs, E_m, E_a, seconds ...);
                   arrays (done only): coefficients (on the subject's own map, object frame
                   as loaded), registered (on the registered map, in the template's frame),
                   points (P, 3) = registered reconstructed on the sampling mesh; when
                   the chain ended with the refinement, aligned (the coefficients before
                   it) and held ((2, J, 3): the landmarks it held, template's and
                   subject's sphere positions), which the group-wise pass reads
  index.jsonl      one JSON line per stored subject (id, key, status, figures, arrays): what
                   status() and table() read, without opening the groups; rewritten from the
                   groups (the truth) each time a run opens the study, appended per subject
  .lock            held (flock) by the one run writing the study
A subject group is written under a temporary name and renamed into place, so a crash or a
kill leaves each subject either complete or absent (absent = "pending", run again). Every
array is one chunk with a crc32c checksum (zarr's codec); a subject's attributes also record
its input files (path, size, mtime_ns, sha256) so that a run recomputes a subject whose
files changed, and the shapes of its arrays so that a run finds a missing chunk.

Reader API (others code against it):
  Study(path)                 open a study folder (read-only)
  .path                       the folder (str)
  .subjects                   ids in manifest order (all rows, whatever their status)
  .status()                   {id: "done" | "failed: reason" | "pending"} ("pending": not run
                              yet, or interrupted)
  .coefficients(registered=True)   (n_done, (L+1)^2, 3) complex128, done subjects in
                              manifest order; registered=False gives the unregistered ones
  .points()                   (n_done, P, 3) correspondence points in the template's frame
  .sampling                   (Vs, Fs): the sampling mesh (unit sphere), (P, 3), (Fs, 3)
  .table()                    dict of numpy arrays, rows = done subjects in manifest order:
                              every manifest column (numeric columns as float, others str)
                              and every per-subject figure (float, NaN where absent)
  .settings                   dict of the settings the study was made with
  .degree                     the expansion degree L
  .template_points()          (P, 3) the template on the sampling mesh, or None
  .done                       ids of the done subjects, in manifest order
  .evaluate(k_max=None)       the shape model's quality: evaluation.shape_model_quality of
                              the points on the sampling mesh
  .array(id, name)            one subject's stored array (checked: SpharmError if damaged)
  .points_dask(chunk=256)     points() as a dask array read from the store chunk subjects a
                              block (for statistics that stream over subjects)
  .analyses                   the study's statistics (analyses.Analyses over the study);
                              .mean, .pca, .group_test, .glm, .classify, .mixed, .regress
                              call it (test_procrustes(), test_shrinkage(): its defaults)
"""
import asyncio
import errno
import fcntl
import hashlib
import json
import os
import shutil
import uuid
from pathlib import Path

import numpy as np

from ..errors import SpharmError
from .._version import VERSION
from .evaluation import shape_model_quality
from .manifest import FILE_COLUMNS, column_values, read_manifest, subject_key  # noqa: F401 (subject_key: API)

from .analyses import Analyses, delegate
from .inference import REGISTERED_SHRINKAGE, TEST_PROCRUSTES, TEST_SHRINKAGE

FORMAT = "spharm-tools study"
FORMAT_VERSION = 2          # 2: crc32c chunks, checksummed inputs, index.jsonl
INDEX = "index.jsonl"
LOCK = ".lock"
SUBJECT_ARRAYS = ("coefficients", "registered", "points", "aligned", "held")


def _zarr():
    try:
        import zarr
    except ImportError:  # pragma: no cover
        raise SpharmError("cohort studies need the zarr package (v3): pip install 'zarr>=3'") from None
    return zarr


def version():
    return ".".join(map(str, VERSION))


def _group(path, mode):
    try:
        return _zarr().open_group(str(path), mode=mode, zarr_format=3)
    except (ValueError, KeyError, TypeError) as e:  # a zarr.json that is not zarr v3 JSON
        raise SpharmError(f"{path}: the study's metadata (zarr.json) is damaged ({type(e).__name__}: "
                          f"{e}); it cannot be read: restore it or start a new --out folder") from None


def _write_group(path, arrays, attrs):
    """A new group (never over an existing one) with its attributes and arrays, each array
    one chunk, compressed, with a crc32c checksum of its stored bytes (a flipped byte fails
    the read instead of reading as a wrong number). One call into zarr's event loop for the
    whole group: per call, the hop to that loop's thread costs as much as the writes."""
    import zarr.api.asynchronous as za  # zarr is optional (studies only); _zarr() says so
    from zarr.codecs import Crc32cCodec, ZstdCodec
    from zarr.core.sync import sync

    async def write():
        g = await za.create_group(store=str(path), attributes=attrs, zarr_format=3, overwrite=False)
        await asyncio.gather(*(g.create_array(k, data=a, chunks=a.shape or None,
                                              compressors=[ZstdCodec(level=0), Crc32cCodec()])
                               for k, a in ((k, np.ascontiguousarray(a)) for k, a in arrays.items())))
    _zarr()
    sync(write())


def _chunk_file(group_dir, name, ndim):
    return Path(group_dir, name, "c", *(["0"] * ndim))


def _chunk_damage(group_dir, arrays):
    """None when every array's one chunk file is there and its crc32c trailer matches, else
    what is wrong (a deleted or altered chunk)."""
    import google_crc32c  # zarr's crc32c codec's own dependency, with zarr
    for name, ndim in arrays.items():
        f = _chunk_file(group_dir, name, ndim)
        try:
            data = f.read_bytes()
        except OSError:
            return f"{name}: chunk file missing"
        if len(data) < 4 or google_crc32c.value(data[:-4]) != int.from_bytes(data[-4:], "little"):
            return f"{name}: checksum mismatch"
    return None


def file_record(path):
    """What a result depends on of an input file: its path, size, mtime and sha256."""
    p = Path(path)
    st = p.stat()
    return {"path": str(p.resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns,
            "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}


def inputs_of(subject):
    """{column: file_record} of a manifest.Subject's files (mesh, sphere, landmarks)."""
    return {c: file_record(getattr(subject, c)) for c in FILE_COLUMNS if getattr(subject, c)}


def inputs_changed(stored, subject):
    """Whether a subject's files differ from the stored records: another path, or other
    contents (hashed again only when size or mtime differ)."""
    now = {c: getattr(subject, c) for c in FILE_COLUMNS if getattr(subject, c)}
    if set(now) != set(stored):
        return True
    for c, f in now.items():
        rec = stored[c]
        p = Path(f)
        try:
            st = p.stat()
            if str(p.resolve()) != rec["path"]:
                return True
            if (st.st_size, st.st_mtime_ns) != (rec["size"], rec["mtime_ns"]) and \
                    hashlib.sha256(p.read_bytes()).hexdigest() != rec["sha256"]:
                return True
        except OSError:
            return True
    return False


def _os_error(e, path):
    """A SpharmError for a write the filesystem refused (full, read-only, no permission)."""
    why = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exceeded",
           errno.EROFS: "the filesystem is read-only", errno.EACCES: "permission denied",
           errno.EPERM: "permission denied"}.get(e.errno, e.strerror or str(e))
    return SpharmError(f"cannot write the study {path}: {why} ({e.filename or path}); every subject "
                       "stored so far is kept: free space or fix the folder's permissions, then run "
                       "the same command again to resume")


def _read_index(path):
    """{id: record} from index.jsonl (the last line of an id wins; a line cut by a kill is
    skipped), or None when there is no index."""
    f = Path(path) / INDEX
    if not f.is_file():
        return None
    out = {}
    for line in f.read_text().splitlines():
        try:
            rec = json.loads(line)
            out[rec["id"]] = rec
        except (ValueError, KeyError, TypeError):
            continue
    return out


class StudyWriter:
    """Creates or reopens a study folder; the only code that writes to it (the client side
    of a run), holding an exclusive lock on it until close(). Settings are compared by
    fingerprint; other settings are refused. On reopening, every subject group is checked
    (chunk files present, crc32c trailers) and a damaged one is removed, to run again."""

    def __init__(self, path, settings, fingerprint, log=None):
        self.path = Path(path)
        self.created = False
        self.damaged = {}
        if self.path.exists() and not self.path.is_dir():
            raise SpharmError(f"--out {self.path} is a file, not a folder: choose a new or empty folder")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._lock = open(self.path / LOCK, "a+")
        except OSError as e:
            raise _os_error(e, self.path) from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock.close()
            raise SpharmError(f"another run is writing the study {self.path} (it holds {self.path / LOCK}); "
                              "wait for it to finish or pass another --out folder") from None
        try:
            self._open(settings, fingerprint)
        except BaseException:
            self.close()
            raise

    def _open(self, settings, fingerprint):
        root = self.path / "zarr.json"
        if root.is_file():
            attrs = _group(self.path, "r").attrs.asdict()
            if attrs.get("format") != FORMAT:
                raise SpharmError(f"{self.path} is a zarr store but not a spharm-tools study; "
                                  "choose another --out folder")
            if attrs.get("fingerprint") != fingerprint:
                old = attrs.get("settings", {})
                diff = ", ".join(f"{k}: {old.get(k)!r} stored, {settings.get(k)!r} asked"
                                 for k in sorted(set(old) | set(settings)) if old.get(k) != settings.get(k))
                raise SpharmError(f"the study {self.path} was made with other settings ({diff or 'fingerprint differs'}); "
                                  "a study keeps one set of settings: pass a new --out folder to start "
                                  "another study, or rerun with the stored settings")
            if attrs.get("format_version", 1) < FORMAT_VERSION:
                raise SpharmError(f"the study {self.path} has format {attrs.get('format_version', 1)} "
                                  f"(this version writes {FORMAT_VERSION}): Study() reads it; to add "
                                  "subjects, run it into a new --out folder")
        elif any(p.name != LOCK for p in self.path.iterdir()):
            raise SpharmError(f"--out {self.path} exists and is not a study: choose a new or empty folder")
        else:
            try:   # "a", never "w" (which deletes): the folder holds only our lock, checked above
                g = _group(self.path, "a")
                g.attrs.update(format=FORMAT, format_version=FORMAT_VERSION,
                               spharm_tools_version=version(), settings=settings,
                               fingerprint=fingerprint)
                g.create_group("subjects")
            except OSError as e:
                raise _os_error(e, self.path) from None
            self.created = True
        self._clean()
        self._records = self._scan()

    def close(self):
        """Release the lock (the lock file stays: removing it would race another run)."""
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def discard(self):
        """Remove a study this writer created (a run that failed before any subject was
        stored must not bind the folder to its settings)."""
        if self.created and not self._records:
            shutil.rmtree(self.path, ignore_errors=True)

    def _clean(self):
        """Remove what an interrupted write left behind (temporary and replaced groups)."""
        for d in list((self.path / "subjects").glob(".*")) + list(self.path.glob(".manifest-*")):
            shutil.rmtree(d, ignore_errors=True) if d.is_dir() else d.unlink(missing_ok=True)

    def _scan(self):
        """{id: record} of every subject group (read from the groups, the truth; the index is
        rewritten from them). A done group with a missing or altered chunk is removed."""
        records = {}
        for d in (self.path / "subjects").iterdir():
            if d.name.startswith(".") or not (d / "zarr.json").is_file():
                continue
            try:
                attrs = json.loads((d / "zarr.json").read_text())["attributes"]
                rec = {k: attrs[k] for k in ("id", "status", "figures")}
                rec.update(key=d.name, inputs=attrs.get("inputs", {}), arrays=attrs.get("arrays", {}))
            except (ValueError, KeyError, TypeError):
                self.damaged[d.name] = "zarr.json damaged"
                shutil.rmtree(d, ignore_errors=True)
                continue
            bad = _chunk_damage(d, rec["arrays"]) if rec["status"] == "done" else None
            if bad:
                self.damaged[rec["id"]] = bad
                shutil.rmtree(d, ignore_errors=True)
                continue
            records[rec["id"]] = rec
        self._write_index(records)
        return records

    def _write_index(self, records):
        tmp = self.path / f".index-{uuid.uuid4().hex}"
        try:
            tmp.write_text("".join(json.dumps(_index_line(r)) + "\n" for r in records.values()))
            os.replace(tmp, self.path / INDEX)
        except OSError as e:
            tmp.unlink(missing_ok=True)
            raise _os_error(e, self.path) from None

    def write_manifest(self, manifest):
        """A copy of the manifest (atomic replace) and, in the root attributes, the folder
        its relative paths are relative to."""
        tmp = self.path / f".manifest-{uuid.uuid4().hex}.csv"
        try:
            tmp.write_text(manifest.text())
            os.replace(tmp, self.path / "manifest.csv")
            _group(self.path, "r+").attrs["manifest_folder"] = str(Path(manifest.path).resolve().parent)
        except OSError as e:
            tmp.unlink(missing_ok=True)
            raise _os_error(e, self.path) from None

    def has_template(self):
        return (self.path / "template" / "zarr.json").is_file()

    def write_template(self, template, Vs, Fs, level):
        """template: dict with coefficients, points, landmark_names, landmarks_sphere,
        landmarks_xyz (or None), source, figures, frame_rotation R and frame_center c (the
        template's frame: x' = R (x - c) for x as loaded). Sampling, then template, each
        written atomically (a run interrupted in between writes the template again)."""
        for name, arrays, attrs in (
                ("sampling", {"vertices": Vs, "faces": Fs}, {"level": int(level)}),
                ("template", {k: template[k] for k in ("coefficients", "points", "landmarks_sphere",
                                                       "landmarks_xyz") if template.get(k) is not None},
                 {"source": template["source"], "landmark_names": template.get("landmark_names") or [],
                  "frame_rotation": template["frame_rotation"], "frame_center": template["frame_center"],
                  "figures": _jsonable(template.get("figures", {}))})):
            self._atomic(self.path / name, arrays, attrs)

    def status(self, sid):
        rec = self._records.get(sid)
        return "pending" if rec is None else rec["status"]

    def changed(self, subject):
        """Whether a stored subject's input files changed since it ran (it runs again)."""
        rec = self._records.get(subject.id)
        return rec is not None and inputs_changed(rec["inputs"], subject)

    def write_subject(self, sid, result, inputs=None):
        """result: {"status": "done"|"failed: ...", "figures": {...}, arrays...}; inputs:
        the file records it was computed from (inputs_of; None: those stored, for a subject
        rewritten from its stored result, as the group-wise pass does)."""
        arrays = {k: result[k] for k in SUBJECT_ARRAYS if result.get(k) is not None}
        if inputs is None:
            inputs = self._records.get(sid, {}).get("inputs", {})
        rec = {"id": sid, "status": result["status"], "figures": _jsonable(result.get("figures", {})),
               "inputs": inputs, "arrays": {k: np.ndim(a) for k, a in arrays.items()}}
        key = subject_key(sid)
        self._atomic(self.path / "subjects" / key, arrays, rec)
        rec["key"] = key
        self._records[sid] = rec
        try:
            with open(self.path / INDEX, "a") as fh:   # one line, appended: a kill cuts at most it
                fh.write(json.dumps(_index_line(rec)) + "\n")
        except OSError as e:
            raise _os_error(e, self.path) from None

    def _atomic(self, final, arrays, attrs):
        """Write a group under a temporary sibling name, then rename it into place."""
        tmp = final.parent / f".tmp-{final.name}-{uuid.uuid4().hex}"
        try:
            _write_group(tmp, arrays, attrs)
            if final.exists():  # a retried subject: move the old group aside, then swap
                old = final.parent / f".old-{final.name}-{uuid.uuid4().hex}"
                os.rename(final, old)
                os.rename(tmp, final)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.rename(tmp, final)
        except OSError as e:
            shutil.rmtree(tmp, ignore_errors=True)
            raise _os_error(e, self.path) from None


def _index_line(rec):
    return {k: rec[k] for k in ("id", "key", "status", "figures", "arrays")}


def _jsonable(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, (np.generic,)):
            v = v.item()
        if isinstance(v, float) and not np.isfinite(v):
            v = None if np.isnan(v) else ("inf" if v > 0 else "-inf")
        out[str(k)] = v
    return out


def _figure(v):
    if v is None:
        return np.nan
    if isinstance(v, str):
        return {"inf": np.inf, "-inf": -np.inf}.get(v, np.nan)
    return float(v)


class Study:
    """Read-only view of a study folder (module docstring). Its statistics are an
    `analyses.Analyses` over the study itself (its points, coefficients, table, sampling
    and points_dask), built with the study's test defaults and held in self.analyses; the
    methods below made by `analyses.delegate` call it, with its signatures and docstrings."""

    mean = delegate("mean")
    pca = delegate("pca")
    group_test = delegate("group_test")
    glm = delegate("glm")
    classify = delegate("classify")
    mixed = delegate("mixed")
    regress = delegate("regress")

    def _registered(self):
        """Whether the pipeline registered every subject into the template's frame."""
        return self.settings.get("register", "none") != "none"

    def test_procrustes(self):
        """"none" for registered subjects (a robust rigid fit put them in one frame), else
        inference.TEST_PROCRUSTES. A least-squares re-alignment of all subjects would spread a
        local group difference over the whole surface and show it as significant far from
        where it is (bench/results/planted_bump.md)."""
        return "none" if self._registered() else TEST_PROCRUSTES

    def test_shrinkage(self):
        """REGISTERED_SHRINKAGE for registered subjects (their points' tangential variance
        is then nearly zero, see inference), else inference.TEST_SHRINKAGE."""
        return REGISTERED_SHRINKAGE if self._registered() else TEST_SHRINKAGE

    def __init__(self, path):
        self.path = str(path)
        p = Path(path)
        if not (p / "zarr.json").is_file():
            raise SpharmError(f"{path} is not a study folder (no zarr.json): run "
                              "`spharm-tools cohort MANIFEST --out STUDY` first")
        self._root = _group(p, "r")
        attrs = self._root.attrs.asdict()
        if attrs.get("format") != FORMAT:
            raise SpharmError(f"{path} is a zarr store but not a spharm-tools study")
        self.settings = dict(attrs["settings"])
        self.fingerprint = attrs["fingerprint"]
        self.version = attrs.get("spharm_tools_version")
        self.degree = int(self.settings["degree"])
        self._manifest = (read_manifest(p / "manifest.csv", base=attrs.get("manifest_folder"), check_files=False)
                          if (p / "manifest.csv").is_file() else None)
        self.subjects = self._manifest.ids if self._manifest else []
        self._groups = {}
        # one file read gives every subject's status and figures (format 2); format 1 reads
        # each subject's group
        self._index = _read_index(p)
        self.analyses = Analyses(self, self.test_procrustes(), self.test_shrinkage())

    def __repr__(self):
        st = list(self.status().values())
        return (f"Study({self.path!r}: {len(st)} subjects, {st.count('done')} done, "
                f"degree {self.degree})")

    def _subject(self, sid):
        if sid not in self._groups:
            d = Path(self.path) / "subjects" / subject_key(sid)
            self._groups[sid] = _group(d, "r") if (d / "zarr.json").is_file() else None
        return self._groups[sid]

    def _record(self, sid):
        """{status, figures} of a subject, from the index (or its group in format 1)."""
        if self._index is not None:
            return self._index.get(sid)
        g = self._subject(sid)
        return None if g is None else {"status": g.attrs["status"],
                                       "figures": dict(g.attrs.get("figures", {}))}

    def status(self):
        """{id: "done" | "failed: reason" | "pending"} in manifest order."""
        out = {}
        for sid in self.subjects:
            r = self._record(sid)
            out[sid] = "pending" if r is None else r["status"]
        return out

    def array(self, sid, name):
        """One stored array of a done subject (coefficients, registered or points). Raises
        SpharmError when its chunk is missing or fails its checksum."""
        d = Path(self.path) / "subjects" / subject_key(sid)
        if not (d / name / "zarr.json").is_file():
            raise SpharmError(f"{self.path}: subject {sid!r} has no stored {name} (status "
                              f"{self.status().get(sid, 'not in the study')!r})")
        a = _zarr().open_array(str(d / name), mode="r", zarr_format=3)   # not via its group: one read
        what = f"{self.path}: the stored {name} of subject {sid!r} is damaged"
        todo = ("; run the same cohort command again: it finds damaged subjects and computes "
                "them again")
        if not _chunk_file(d, name, a.ndim).is_file():
            raise SpharmError(f"{what} (its chunk file is missing){todo}")
        try:
            return a[...]
        except ValueError as e:  # the crc32c codec: "Stored and computed checksum do not match"
            raise SpharmError(f"{what} ({e}){todo}") from None

    @property
    def done(self):
        return [sid for sid, s in self.status().items() if s == "done"]

    def _stack(self, name, shape_tail, dtype, ids=None):
        ids = self.done if ids is None else ids
        if not ids:
            return np.empty((0,) + shape_tail, dtype)
        return np.stack([self.array(sid, name) for sid in ids])

    def points_dask(self, chunk=256):
        """The points of points() as a dask array (n_done, P, 3), chunk subjects per block,
        read from the store block by block when computed (statistics that stream over
        subjects take it; memory: one block, chunk x P x 3 x 8 bytes, per task)."""
        import dask  # optional: only the streaming statistics ask for a dask array
        import dask.array as da
        ids, P = self.done, len(self.sampling[0])
        blocks = [da.from_delayed(dask.delayed(self._stack)("points", (P, 3), np.float64, ids[i:i + chunk]),
                                  shape=(len(ids[i:i + chunk]), P, 3), dtype=np.float64)
                  for i in range(0, len(ids), chunk)]
        return da.concatenate(blocks) if blocks else da.zeros((0, P, 3), chunks=(1, P, 3))

    def coefficients(self, registered=True):
        """(n_done, (L+1)^2, 3) complex128, done subjects in manifest order."""
        return self._stack("registered" if registered else "coefficients",
                           ((self.degree + 1) ** 2, 3), np.complex128)

    def points(self):
        """(n_done, P, 3) float64: correspondence points in the template's frame."""
        return self._stack("points", (len(self.sampling[0]), 3), np.float64)

    @property
    def sampling(self):
        g = self._root["sampling"]
        return g["vertices"][...], g["faces"][...]

    def template_points(self):
        """(P, 3) the template reconstructed on the sampling mesh, or None."""
        if "template" not in self._root:
            return None
        return self._root["template"]["points"][...]

    def template(self):
        """The template group's attributes: source (subject id or mesh file), landmark_names,
        figures, frame_rotation R and frame_center c (its frame: x' = R (x - c))."""
        return self._root["template"].attrs.asdict() if "template" in self._root else None

    def evaluate(self, k_max=None, **options):
        """evaluation.shape_model_quality(self.points(), sampling faces, k_max, **options):
        compactness, generalization, specificity (point to point) and
        generalization_surface, specificity_surface (point to surface), (k_max,) arrays."""
        return shape_model_quality(self.points(), self.sampling[1], k_max, **options)

    def figures(self, sid):
        r = self._record(sid)
        return {} if r is None else dict(r.get("figures") or {})

    def table(self):
        """Dict of numpy arrays, one row per done subject (manifest order): the manifest's
        columns (numeric ones as float, others as str) and the per-subject figures."""
        ids = self.done
        rows = {r["id"]: r for r in self._manifest.rows} if self._manifest else {}
        out = {}
        for col in (self._manifest.columns if self._manifest else ["id"]):
            vals = [rows.get(sid, {}).get(col, "") for sid in ids]
            out[col] = np.array(vals, dtype=str) if col in ("id", "group", "mesh", "sphere", "landmarks") \
                else column_values(vals)
        figs = [self.figures(sid) for sid in ids]
        for k in sorted({k for f in figs for k in f}):
            if k in out:
                continue
            vals = [f.get(k) for f in figs]
            if all(isinstance(v, str) and v not in ("inf", "-inf") for v in vals if v is not None):
                out[k] = np.array(["" if v is None else v for v in vals], dtype=str)
            else:
                out[k] = np.array([_figure(v) for v in vals], dtype=float)
        return out
