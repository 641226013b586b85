"""Fuzzing the input step: corrupted shared meshes, random arrays and random file bytes.
check_mesh either returns its report or raises MeshError with a known defect and valid vertex
indices; load_mesh either returns arrays or raises SpharmError. Nothing crashes, nothing else
is raised, the inputs are never modified. Seeded and bounded (a few hundred cases)."""
import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.mesh_io import save_mesh

DEFECTS = {"empty", "bad_shape", "non_finite", "coordinate_overflow", "index_out_of_range",
           "repeated_index_faces", "degenerate_faces",
           "duplicate_faces", "open_boundary", "non_manifold_edge", "non_manifold_vertex",
           "multiple_components", "inconsistent_orientation", "genus", "unreferenced_vertices"}
BASES = ["meshes/knight_502", "meshes/cow_2904", "invalid/neg_cow_pinch_2903",
         "invalid/neg_blobby_3cc"]


def checked(V, F):
    """check_mesh's outcome, asserting the contract; returns the defect ("none" if valid)."""
    before = [np.array(a, copy=True) if isinstance(a, np.ndarray) else None for a in (V, F)]
    try:
        r = sp.check_mesh(V, F)
        outcome = "none"
        assert r["genus"] == 0 and r["components"] == 1 and r["euler_characteristic"] == 2
    except sp.MeshError as e:
        outcome = e.defect
        assert e.defect in DEFECTS, e.defect
        assert str(e)
        elements = np.asarray(e.elements)
        if elements.size:
            assert elements.min() >= 0 and elements.max() < len(V)
    for a, b in zip((V, F), before):
        if b is not None:
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    return outcome


def corrupt(rng, V, F):
    """One random corruption of a copy of (V, F)."""
    V, F = V.copy(), F.copy()
    n, m = len(V), len(F)
    kind = rng.integers(9)
    k = int(rng.integers(1, 6))
    rows = rng.integers(m, size=k)
    if kind == 0:  # swap single entries between faces
        cols = rng.integers(3, size=(2, k))
        other = rng.integers(m, size=k)
        F[rows, cols[0]], F[other, cols[1]] = F[other, cols[1]], F[rows, cols[0]]
    elif kind == 1:  # out of range, negative or far out
        F[rows, rng.integers(3, size=k)] = rng.choice([-1, -n, n, n + 7, 2**31 - 1, -2**31], size=k)
    elif kind == 2:  # duplicated faces, in another winding
        F = np.vstack([F, F[rows][:, ::-1]])
    elif kind == 3:  # removed faces
        F = np.delete(F, rows, axis=0)
    elif kind == 4:  # repeated index inside a face
        F[rows, 1] = F[rows, 0]
    elif kind == 5:  # NaN / Inf coordinates
        V[rng.integers(n, size=k), rng.integers(3, size=k)] = rng.choice([np.nan, np.inf, -np.inf], size=k)
    elif kind == 6:  # flipped faces
        F[rows] = F[rows][:, ::-1]
    elif kind == 7:  # random extra faces
        F = np.vstack([F, rng.integers(n, size=(k, 3))])
    else:  # faces shuffled and vertices merged into one
        F = F[rng.permutation(m)]
        F[F == F[0, 0]] = F[0, 1]
    return V, F


def test_corrupted_shared_meshes(shared_data):
    rng = np.random.default_rng(20091)
    seen = set()
    for base in BASES:
        V, F = sp.load_mesh(shared_data / f"{base}.ply")
        for _ in range(60):
            seen.add(checked(*corrupt(rng, V, F)))
    # The corruptions reach most of the check's branches.
    assert {"index_out_of_range", "non_finite", "repeated_index_faces", "duplicate_faces",
            "open_boundary", "inconsistent_orientation"} <= seen


def random_arrays(rng):
    n, m = int(rng.integers(0, 40)), int(rng.integers(0, 60))
    kind = rng.integers(9)
    if kind == 0:  # random triangles over few vertices: any topology
        return rng.normal(size=(n, 3)), rng.integers(-2, n + 2, size=(m, 3))
    if kind == 1:  # in range, small meshes with many coincidences
        return rng.integers(0, 3, size=(n, 3)).astype(float), rng.integers(0, max(n, 1), size=(m, 3))
    if kind == 2:  # wrong shapes
        shapes = [(n,), (n, 2), (n, 4), (n, 3, 1), (0, 3), ()]
        return (rng.normal(size=shapes[rng.integers(len(shapes))]),
                rng.integers(0, max(n, 1), size=shapes[rng.integers(len(shapes))]))
    if kind == 3:  # other dtypes
        dtypes = [np.float32, np.int8, np.uint8, np.int64, np.uint64, np.float64, bool, complex]
        return (rng.normal(size=(n, 3)).astype(dtypes[rng.integers(len(dtypes))]),
                rng.integers(0, max(n, 1), size=(m, 3)).astype(dtypes[rng.integers(len(dtypes))]))
    if kind == 4:  # extreme coordinates
        return rng.choice([0.0, 1e308, -1e308, 5e-324, np.nan], size=(n, 3)), rng.integers(0, max(n, 1), size=(m, 3))
    if kind == 5:  # a valid blob, vertices renumbered, a few faces maybe dropped
        S, G = sp.icosphere(1)
        perm = rng.permutation(len(S))
        return S[np.argsort(perm)], perm[G][: len(G) - int(rng.integers(2)) * n // 10]
    if kind == 7 and n >= 3:  # distinct random triangles: any topology, no repeats
        F = np.unique(np.sort(np.argsort(rng.random((m, n)), axis=1)[:, :3], axis=1), axis=0)
        return rng.normal(size=(n, 3)), F
    if kind == 6:  # Python lists, possibly ragged
        return [[0.0, 1.0, 2.0]] * n + [[1.0]] * int(rng.integers(2)), [[0, 1, 2]] * m
    return None if rng.integers(2) else "mesh", [[0, 1, 2]]


def test_random_arrays():
    rng = np.random.default_rng(11)
    outcomes = [checked(*random_arrays(rng)) for _ in range(300)]
    assert "bad_shape" in outcomes and "empty" in outcomes and "none" in outcomes


@pytest.mark.filterwarnings("ignore::FutureWarning")  # meshio's PLY reader on 1-index rows
@pytest.mark.parametrize("ext", [".ply", ".obj", ".off", ".stl"])
def test_random_file_bytes(tmp_path, shared_data, ext):
    rng = np.random.default_rng(len(ext) + ord(ext[1]))
    V, F = sp.load_mesh(shared_data / "meshes" / "knight_502.ply")
    good = tmp_path / f"good{ext}"
    if ext == ".stl":  # written by hand: save_mesh does not write STL
        tris = V[F].astype("<f4")
        good.write_bytes(b"\0" * 80 + np.uint32(len(F)).tobytes() + b"".join(
            b"\0" * 12 + t.tobytes() + b"\0\0" for t in tris))
    else:
        save_mesh(good, V, F)
    raw = np.frombuffer(good.read_bytes(), np.uint8)
    for i in range(25):
        b = raw[: rng.integers(1, len(raw) + 1)].copy() if i % 5 == 0 else raw.copy()  # cut short
        at = rng.integers(len(b), size=int(rng.integers(1, 20)))
        b[at] = rng.integers(256, size=len(at))
        path = tmp_path / f"f{i}{ext}"
        path.write_bytes(b.tobytes())
        try:
            W, G = sp.load_mesh(path)
        except sp.SpharmError:
            continue
        assert W.dtype == np.float64 and W.shape[1:] == (3,) and G.dtype == np.int32 and G.shape[1:] == (3,)
        checked(W, G)


# ------------------------------------------------------------- loaders: headers against bodies

def _ply_counts(raw):
    """{element: count} of a PLY header, read independently of the loader (regex on the text)."""
    import re
    head = raw.split(b"end_header", 1)[0].decode("latin-1")
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"^element (\w+) (\d+)\s*$", head, re.M)}


def _off_counts(raw):
    t = [ln.split("#", 1)[0].split() for ln in raw.decode("latin-1").splitlines()]
    t = [x for x in t if x]
    head = t[0][1:] if len(t[0]) > 1 else t[1]
    return int(head[0]), int(head[1])


def _agrees(ext, raw, V, F):
    """The accepted mesh holds exactly what the file's header (or line count) announces."""
    if ext in (".ply", ".ply-ascii"):
        c = _ply_counts(raw)
        return len(V) == c["vertex"] and len(F) == c["face"]  # knight: triangles only
    if ext == ".off":
        nv, nf = _off_counts(raw)
        return len(V) == nv and len(F) == nf
    if ext == ".obj":
        lines = [ln.split() for ln in raw.decode("latin-1").splitlines()]
        return (len(V) == sum(1 for t in lines if t and t[0] == "v") and
                len(F) == sum(max(len(t) - 3, 0) for t in lines if t and t[0] == "f"))  # fans
    if raw[:5] == b"solid" and b"facet" in raw:
        return len(F) == raw.count(b"facet normal")
    return len(raw) == 84 + 50 * len(F) == 84 + 50 * int(np.frombuffer(raw, "<u4", 1, 80)[0])


def _good_file(tmp_path, ext, V, F):
    """Bytes of knight_502 in one format (".ply-ascii": ascii PLY written here)."""
    if ext == ".stl":
        tris = V[F].astype("<f4")
        return b"\0" * 80 + np.uint32(len(F)).tobytes() + b"".join(
            b"\0" * 12 + t.tobytes() + b"\0\0" for t in tris)
    if ext == ".ply-ascii":
        head = (f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty double x\n"
                f"property double y\nproperty double z\nelement face {len(F)}\n"
                "property list uchar int vertex_indices\nend_header\n")
        return (head + "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in V) +
                "".join(f"3 {a} {b} {c}\n" for a, b, c in F)).encode()
    path = tmp_path / f"good{ext}"
    save_mesh(path, V, F)
    return path.read_bytes()


def _mutate(rng, raw, text):
    """One structured mutation: header counts changed (by a little, a lot, to 2^31 - 1), the
    body cut or extended, lines dropped or repeated, tokens dropped, bytes flipped."""
    kind = int(rng.integers(7))
    if kind == 0 or kind == 1:  # a count in the header (or the OFF counts line)
        import re
        s = raw.decode("latin-1")
        nums = [m for m in re.finditer(r"(?:element \w+ |^)(\d+)", s[:400], re.M)]
        if nums:
            m = nums[int(rng.integers(len(nums)))]
            n = int(m.group(1))
            new = int(rng.choice([n + 1, n - 1, n + 98, max(n // 2, 0), 40_000_000, 2**31 - 1, 0]))
            return (s[:m.start(1)] + str(max(new, 0)) + s[m.end(1):]).encode("latin-1")
    if kind == 2:  # cut short
        return raw[: int(rng.integers(1, len(raw)))]
    if kind == 3:  # extra data after the body
        return raw + (b"3 1 2 3\n" if text else bytes(rng.integers(256, size=int(rng.integers(1, 60)), dtype=np.uint8)))
    if kind == 4 and text:  # a line dropped or repeated
        lines = raw.split(b"\n")
        i = int(rng.integers(len(lines)))
        lines = lines[:i] + lines[i + 1:] if rng.integers(2) else lines[:i] + [lines[i]] + lines[i:]
        return b"\n".join(lines)
    if kind == 5 and text:  # a token dropped from a line
        lines = raw.split(b"\n")
        i = int(rng.integers(len(lines)))
        t = lines[i].split()
        if len(t) > 1:
            del t[int(rng.integers(len(t)))]
            lines[i] = b" ".join(t)
        return b"\n".join(lines)
    b = np.frombuffer(raw, np.uint8).copy()  # bytes flipped
    at = rng.integers(len(b), size=int(rng.integers(1, 8)))
    b[at] = rng.integers(256, size=len(at))
    return b.tobytes()


@pytest.mark.slow
@pytest.mark.parametrize("ext", [".ply", ".ply-ascii", ".obj", ".off", ".stl"])
def test_mutated_files_are_refused_or_agree_with_their_header(tmp_path, shared_data, ext):
    """0 crashes (nothing but SpharmError is raised), 0 accepted files whose header disagrees
    with their body; 150 seeded mutations per format."""
    V, F = sp.load_mesh(shared_data / "meshes" / "knight_502.ply")
    raw = _good_file(tmp_path, ext, V, F)
    suffix = ".ply" if ext == ".ply-ascii" else ext
    rng = np.random.default_rng(sum(map(ord, ext)))
    accepted = refused = 0
    for i in range(150):
        data = _mutate(rng, raw, text=ext not in (".ply", ".stl"))
        path = tmp_path / f"m{i}{suffix}"
        path.write_bytes(data)
        try:
            W, G = sp.load_mesh(path)
        except sp.SpharmError as e:
            assert str(path) in str(e) or path.name in str(e), str(e)  # the file is named
            refused += 1
            continue
        accepted += 1
        assert W.dtype == np.float64 and W.shape[1:] == (3,) and G.dtype == np.int32
        assert _agrees(ext, data, W, G), f"case {i}: accepted a file whose header disagrees"
        checked(W, G)
    assert refused >= 30  # the mutations do reach the refusals
