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
A subject group is written under a temporary name and renamed into place, so a crash or a
kill leaves each subject either complete or absent (absent = "pending", run again).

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
"""
import json
import os
import shutil
import uuid
from pathlib import Path
from urllib.parse import quote

import numpy as np

from ..errors import SpharmError
from .manifest import column_values, read_manifest

from .statistics import REGISTERED_SHRINKAGE, StatisticsMixin

FORMAT = "spharm-tools study"
FORMAT_VERSION = 1


def _zarr():
    try:
        import zarr
    except ImportError:  # pragma: no cover
        raise SpharmError("cohort studies need the zarr package (v3): pip install 'zarr>=3'") from None
    return zarr


def subject_key(sid):
    """The folder name of a subject: its id, percent-encoded (no '/', '.' or '%' left)."""
    return quote(sid, safe="-_").replace(".", "%2E") or "%00"


def version():
    from .. import bl_info
    return ".".join(map(str, bl_info["version"]))


def _group(path, mode):
    return _zarr().open_group(str(path), mode=mode, zarr_format=3)


def _put(group, name, array):
    a = np.ascontiguousarray(array)
    group.create_array(name, data=a, chunks=a.shape or None, overwrite=True)


class StudyWriter:
    """Creates or reopens a study folder; the only code that writes to it (the client side
    of a run). Settings are compared by fingerprint; other settings are refused."""

    def __init__(self, path, settings, fingerprint):
        self.path = Path(path)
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
        elif self.path.exists() and any(self.path.iterdir()):
            raise SpharmError(f"--out {self.path} exists and is not a study: choose a new or empty folder")
        else:
            self.path.mkdir(parents=True, exist_ok=True)
            g = _group(self.path, "w")
            g.attrs.update(format=FORMAT, format_version=FORMAT_VERSION, spharm_tools_version=version(),
                           settings=settings, fingerprint=fingerprint)
            g.create_group("subjects")
        self._clean()

    def _clean(self):
        """Remove what an interrupted write left behind (temporary and replaced groups)."""
        for d in (self.path / "subjects").glob(".*"):
            shutil.rmtree(d, ignore_errors=True)

    def write_manifest(self, manifest):
        """A copy of the manifest (atomic replace) and, in the root attributes, the folder
        its relative paths are relative to."""
        tmp = self.path / f".manifest-{uuid.uuid4().hex}.csv"
        tmp.write_text(manifest.text())
        os.replace(tmp, self.path / "manifest.csv")
        _group(self.path, "r+").attrs["manifest_folder"] = str(Path(manifest.path).resolve().parent)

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
        p = self.path / "subjects" / subject_key(sid) / "zarr.json"
        if not p.is_file():
            return "pending"
        return json.loads(p.read_text())["attributes"]["status"]

    def write_subject(self, sid, result):
        """result: {"status": "done"|"failed: ...", "figures": {...}, arrays...}."""
        arrays = {k: result[k] for k in ("coefficients", "registered", "points", "aligned", "held")
                  if result.get(k) is not None}
        attrs = {"id": sid, "status": result["status"], "figures": _jsonable(result.get("figures", {}))}
        self._atomic(self.path / "subjects" / subject_key(sid), arrays, attrs)

    def _atomic(self, final, arrays, attrs):
        """Write a group under a temporary sibling name, then rename it into place."""
        tmp = final.parent / f".tmp-{final.name}-{uuid.uuid4().hex}"
        g = _group(tmp, "w")
        for k, a in arrays.items():
            _put(g, k, a)
        g.attrs.update(attrs)
        if final.exists():  # a retried subject: move the old group aside, then swap
            old = final.parent / f".old-{final.name}-{uuid.uuid4().hex}"
            os.rename(final, old)
            os.rename(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, final)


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


class Study(StatisticsMixin):
    """Read-only view of a study folder (module docstring)."""

    def _registered(self):
        """Whether the pipeline registered every subject into the template's frame."""
        return self.settings.get("register", "none") != "none"

    def test_procrustes(self):
        """"none" for registered subjects (a robust rigid fit put them in one frame), else
        the statistics default. A least-squares re-alignment of all subjects would spread a
        local group difference over the whole surface and show it as significant far from
        where it is (bench/results/planted_bump.md)."""
        return "none" if self._registered() else super().test_procrustes()

    def test_shrinkage(self):
        """REGISTERED_SHRINKAGE for registered subjects (their points' tangential variance
        is then nearly zero, see statistics), else the statistics default."""
        return REGISTERED_SHRINKAGE if self._registered() else super().test_shrinkage()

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

    def __repr__(self):
        st = list(self.status().values())
        return (f"Study({self.path!r}: {len(st)} subjects, {st.count('done')} done, "
                f"degree {self.degree})")

    def _subject(self, sid):
        if sid not in self._groups:
            d = Path(self.path) / "subjects" / subject_key(sid)
            self._groups[sid] = _group(d, "r") if (d / "zarr.json").is_file() else None
        return self._groups[sid]

    def status(self):
        """{id: "done" | "failed: reason" | "pending"} in manifest order."""
        out = {}
        for sid in self.subjects:
            g = self._subject(sid)
            out[sid] = "pending" if g is None else g.attrs["status"]
        return out

    @property
    def done(self):
        return [sid for sid, s in self.status().items() if s == "done"]

    def _stack(self, name, shape_tail, dtype):
        ids = self.done
        if not ids:
            return np.empty((0,) + shape_tail, dtype)
        return np.stack([self._subject(sid)[name][...] for sid in ids])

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
        from .evaluation import shape_model_quality
        return shape_model_quality(self.points(), self.sampling[1], k_max, **options)

    def figures(self, sid):
        g = self._subject(sid)
        return {} if g is None else dict(g.attrs.get("figures", {}))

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
