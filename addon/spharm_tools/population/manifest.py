"""The cohort manifest: a CSV file naming one subject per row.

Columns (header row required, names case-sensitive):
  id         required, unique, non-empty: the subject's name in the study
  mesh       required: a mesh file, any format `load_mesh` reads (relative to the manifest)
  sphere     optional: a mesh file with the same vertices on a sphere (its map; any radius)
  landmarks  optional: a landmark JSON file, as batch.py reads it: {"LM_01": vertex, ...}
             or {"landmark_vertices": [v1, v2, ...]} (named LM_01, LM_02, ...)
  group      optional: the subject's group label
  proxy      optional: auto, always or never (empty: never): map the mesh through a genus-0
             proxy (sp.sphere_map), so open, multi-part, non-manifold or very large meshes
             take part; never keeps the certified map of a clean genus-0 mesh only
  any other  kept as a covariate (numeric columns as float, others as str in Study.table())

Empty cells of optional columns mean "not given". Rows are numbered as in a spreadsheet: the
header is row 1, the first subject row 2; every error names that row and the column.
"""
import csv
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

import numpy as np

from ..errors import SpharmError
from ..proxy import PROXY_MODES

REQUIRED = ("id", "mesh")
FILE_COLUMNS = ("mesh", "sphere", "landmarks")
LANDMARK_PREFIX = "LM_"
# A subject's folder name (its id, percent-encoded) must leave room, within a file name's 255
# bytes, for the temporary prefix and suffix a write adds (store.py).
MAX_KEY = 200


def subject_key(sid):
    """The folder name of a subject: its id, percent-encoded (no '/', '.' or '%' left)."""
    return quote(sid, safe="-_").replace(".", "%2E") or "%00"


@dataclass
class Subject:
    """One manifest row: id, row number (header = 1), resolved file paths (None when not
    given), group ('' when not given) and the other columns as strings."""
    id: str
    row: int
    mesh: str
    sphere: str = None
    landmarks: str = None
    group: str = ""
    covariates: dict = field(default_factory=dict)
    label: str = None   # set for a template given as a file: messages name it instead
    proxy: str = "never"

    def where(self, column):
        """'manifest row R, column C (id X)': the prefix of every message about this row."""
        if self.label:
            return self.label
        return f"manifest row {self.row}, column {column} (id {self.id!r})"


@dataclass
class Manifest:
    path: str
    columns: list
    rows: list          # the raw rows as dicts of strings, in file order
    subjects: list      # Subject per row, same order

    @property
    def ids(self):
        return [s.id for s in self.subjects]

    def text(self):
        """The manifest's CSV text, as stored in the study."""
        return Path(self.path).read_text()


def read_manifest(path, base=None, check_files=True):
    """Read and check a manifest CSV (module docstring).

    base: the folder relative paths are resolved against (default: the manifest's own);
    check_files=False skips the existence check (a study reading its stored copy).
    Raises SpharmError naming the row and column for: a missing required column, an empty or
    duplicate id, an empty mesh cell, a file that does not exist. Files are only checked for
    existence here; meshes are read by the pipeline (a bad mesh fails that subject alone).
    """
    p = Path(path)
    if not p.is_file():
        raise SpharmError(f"no such manifest file: {str(p)!r}")
    try:
        text = p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise SpharmError(f"{p}: the manifest is not UTF-8 text (byte {e.start}: {e.reason}); "
                          "save it as UTF-8 (a spreadsheet's 'CSV UTF-8')") from None
    except OSError as e:
        raise SpharmError(f"{p}: the manifest cannot be read ({e.strerror})") from None
    # a spreadsheet's UTF-8 export starts with a byte-order mark: not part of the first column
    text = text[1:] if text.startswith("\ufeff") else text
    with io.StringIO(text, newline="") as fh:
        reader = csv.DictReader(fh)
        columns = [c.strip() for c in (reader.fieldnames or [])]
        missing = [c for c in REQUIRED if c not in columns]
        if missing:
            raise SpharmError(f"{p}: row 1 (header) lacks the required column(s) {', '.join(missing)}; "
                              f"the header must name at least id,mesh (it has {','.join(columns) or 'nothing'})")
        if len(set(columns)) != len(columns):
            dup = next(c for c in columns if columns.count(c) > 1)
            raise SpharmError(f"{p}: row 1 (header) names column {dup!r} twice")
        rows = []
        for raw in reader:
            if None in raw:
                raise SpharmError(f"{p}: manifest row {reader.line_num} has more cells than the "
                                  f"header's {len(columns)} columns")
            rows.append({c.strip(): (v or "").strip() for c, v in raw.items()})
    if not rows:
        raise SpharmError(f"{p}: the manifest has no subject rows")
    base = Path(base) if base is not None else p.resolve().parent
    seen = {}
    subjects = []
    for k, r in enumerate(rows):
        row = k + 2
        sid = r["id"]
        if not sid:
            raise SpharmError(f"{p}: manifest row {row}, column id is empty: every subject needs an id")
        if sid in seen:
            raise SpharmError(f"{p}: manifest row {row}, column id: duplicate id {sid!r} "
                              f"(first at row {seen[sid]}); ids must be unique")
        seen[sid] = row
        if len(subject_key(sid)) > MAX_KEY:
            raise SpharmError(f"{p}: manifest row {row}, column id: the id {sid[:40]!r}... is too long "
                              f"({len(subject_key(sid))} characters as a folder name, at most {MAX_KEY}; "
                              "ASCII letters, digits, - and _ take 1 each, other characters 3 to 12): "
                              "use a shorter id")
        files = {}
        for col in FILE_COLUMNS:
            cell = r.get(col, "")
            if not cell:
                if col == "mesh":
                    raise SpharmError(f"{p}: manifest row {row}, column mesh is empty (id {sid!r})")
                files[col] = None
                continue
            f = Path(cell)
            f = f if f.is_absolute() else base / f
            if check_files and not f.is_file():
                raise SpharmError(f"{p}: manifest row {row}, column {col} (id {sid!r}): "
                                  f"no such file {cell!r} (paths are relative to the manifest's folder)")
            if col == "sphere" and check_files and os.path.samefile(f, files["mesh"]):
                raise SpharmError(f"{p}: manifest row {row}, column sphere (id {sid!r}): names the mesh "
                                  f"itself ({cell!r}); the sphere cell is the mesh's map, a file with "
                                  "the same vertices on a sphere (leave it empty to compute the map)")
            files[col] = str(f)
        proxy = r.get("proxy", "") or "never"
        if proxy not in PROXY_MODES:
            raise SpharmError(f"{p}: manifest row {row}, column proxy (id {sid!r}): {proxy!r} is not "
                              f"one of {', '.join(PROXY_MODES)} (empty: never)")
        cov = {c: r[c] for c in columns if c not in REQUIRED + FILE_COLUMNS + ("group", "proxy")}
        subjects.append(Subject(id=sid, row=row, group=r.get("group", ""), covariates=cov, proxy=proxy,
                                **files))
    return Manifest(path=str(p), columns=columns, rows=rows, subjects=subjects)


def read_landmarks(path, prefix=LANDMARK_PREFIX):
    """{name: vertex index} from a landmark JSON file (the format batch.py reads; batch.py
    imports bpy at module level, hence this bpy-free reader). Raises SpharmError for a file
    that is not such JSON."""
    try:
        data = json.loads(Path(path).read_text())
        if isinstance(data, dict) and "landmark_vertices" in data:
            return {f"{prefix}{k + 1:02d}": int(v) for k, v in enumerate(data["landmark_vertices"])}
        if not isinstance(data, dict):
            raise TypeError("not a JSON object")
        return {str(k): int(v) for k, v in data.items()}
    except (OSError, ValueError, TypeError) as e:
        raise SpharmError(f"{path}: not a landmark JSON file ({{\"LM_01\": vertex index, ...}} or "
                          f"{{\"landmark_vertices\": [...]}}): {e}") from None


def landmark_order(names):
    """Landmark names sorted as the add-on orders vertex groups: by name."""
    return sorted(names)


def column_values(values):
    """A manifest column as a numpy array: float when every non-empty cell parses as a number
    (empty cells become NaN), else str."""
    try:
        return np.array([float(v) if v != "" else np.nan for v in values], dtype=float)
    except ValueError:
        return np.array(values, dtype=str)
