"""Mesh files: every shared PLY loads exactly as an independent reader (shared/tools/
meshcheck.py) sees it; PLY/OBJ/OFF keep vertices unwelded and in order and round-trip exactly;
STL soups are welded by exact position; polygons become fans; bad files raise SpharmError."""
import importlib.util
import re
import struct

import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools.mesh_io import save_mesh


@pytest.fixture(scope="module")
def oracle_load(shared_data):
    spec = importlib.util.spec_from_file_location("meshcheck_oracle", shared_data.parent / "tools" / "meshcheck.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.load


def test_every_shared_ply_loads_as_the_oracle_reads_it(shared_data, oracle_load):
    paths = sorted(shared_data.glob("*/*.ply"))
    assert len(paths) >= 68
    for path in paths:
        V, F = sp.load_mesh(path)
        Vo, Fo = oracle_load(str(path))
        assert V.dtype == np.float64 and F.dtype == np.int32 and V.flags.c_contiguous
        assert np.array_equal(V, Vo), path.name
        assert np.array_equal(F, np.asarray(Fo)), path.name


def test_coincident_vertices_stay_apart(shared_data, tmp_path):
    # cow_2904 has one exactly coincident pair of topologically distinct vertices.
    V, F = sp.load_mesh(shared_data / "meshes" / "cow_2904.ply")
    assert len(V) == 2904 and len(np.unique(V, axis=0)) == 2903
    for ext in (".ply", ".obj", ".off"):
        save_mesh(tmp_path / f"cow{ext}", V, F)
        V2, F2 = sp.load_mesh(tmp_path / f"cow{ext}")
        assert np.array_equal(V2, V) and np.array_equal(F2, F), ext
        sp.check_mesh(V2, F2)


@pytest.mark.parametrize("ext", [".ply", ".obj", ".off", ".PLY"])
def test_round_trip_is_exact(tmp_path, ext):
    rng = np.random.default_rng(3)
    S, F = sp.icosphere(1)
    V = S * rng.uniform(0.5, 2, (len(S), 1)) * 1e-3 + rng.normal(size=3) * 1e5
    save_mesh(str(tmp_path / f"m{ext}"), V, F)
    V2, F2 = sp.load_mesh(str(tmp_path / f"m{ext}"))
    assert np.array_equal(V2, V) and np.array_equal(F2, F)


def write_stl(path, tris, binary):
    if binary:
        with open(path, "wb") as fh:
            fh.write(b"\0" * 80 + struct.pack("<I", len(tris)))
            for t in tris.astype("<f4"):
                fh.write(b"\0" * 12 + t.tobytes() + b"\0\0")
    else:
        with open(path, "w") as fh:
            fh.write("solid s\n")
            for t in tris:
                fh.write(" facet normal 0 0 0\n  outer loop\n")
                fh.writelines(f"   vertex {x!r} {y!r} {z!r}\n" for x, y, z in t)
                fh.write("  endloop\n endfacet\n")
            fh.write("endsolid s\n")


@pytest.mark.parametrize("binary", [True, False])
def test_stl_is_welded_by_exact_position(tmp_path, binary):
    S, F = sp.icosphere(2)
    S = S.astype(np.float32).astype(np.float64)  # binary STL stores float32
    write_stl(tmp_path / "s.stl", S[F], binary)
    V, G = sp.load_mesh(tmp_path / "s.stl")
    assert len(V) == len(S) and len(G) == len(F)
    assert np.array_equal(V[G], S[F])  # the same triangles, corner for corner
    first_seen = np.unique(F.ravel(), return_index=True)[1]
    assert np.array_equal(V, S[F.ravel()[np.sort(first_seen)]])  # order of first appearance
    assert sp.check_mesh(V, G)["genus"] == 0


SQUARE = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]


@pytest.mark.parametrize("name, text, V, F", [
    ("colours.off",
     "COFF 6 3 0  # counts on the header line, colours after the coordinates\n"
     "0 0 0 255 0 0 255\n1 0 0 255 0 0 255\n1 1 0 0 0 0 255\n0 1 0 0 0 0 255\n"
     "0 0 1 0 0 0 255\n\n2 0 1 0 0 0 255\n4 0 1 2 3 10 20 30\n5 0 1 2 3 4\n3 3 4 5\n",
     SQUARE + [[0, 0, 1], [2, 0, 1]],
     [[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 2, 3], [0, 3, 4], [3, 4, 5]]),
    ("comments.off", "OFF\n# comment\n\n3 1 0\n0 0 0\n1 0 0\n1 1 0\n3 0 1 2\n",
     SQUARE[:3], [[0, 1, 2]]),
    ("textured.obj",
     "# quads, v with colours, fewer vt than v\nv 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 1 1 0\n"
     "v 0 1 0\nvt 0 0\nvn 0 0 1\ng part\nusemtl m\ns off\nf 1/1/1 2/1/1 3/1/1 4/1/1\n"
     "v 0 0 1\nf -5//1 -4//1 -1//1\nl 1 2\n",  # relative indices count from the last v so far
     SQUARE + [[0, 0, 1]], [[0, 1, 2], [0, 2, 3], [0, 1, 4]]),
    ("quads.ply",
     "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 5\nproperty double x\n"
     "property double y\nproperty double z\nelement face 3\n"
     "property list uchar int vertex_indices\nend_header\n"
     "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 0.5 1\n4 3 2 1 0\n3 0 1 4\n3 1 2 4\n",
     SQUARE + [[0.5, 0.5, 1]], [[3, 2, 1], [3, 1, 0], [0, 1, 4], [1, 2, 4]]),
])
def test_text_formats_keep_vertices_and_split_polygons_into_fans(tmp_path, name, text, V, F):
    (tmp_path / name).write_text(text)
    V2, F2 = sp.load_mesh(tmp_path / name)
    assert V2.tolist() == V and F2.tolist() == F


@pytest.mark.parametrize("name, text, words", [
    ("missing.ply", None, "no such mesh file"),
    ("mesh.xyz", "", "unknown mesh format '.xyz'"),
    ("mesh", "", "unknown mesh format '(none)'"),
    ("points.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                   "property float z\nend_header\n0 0 0\n", "has no faces"),
    ("points.obj", "v 0 0 0\nv 1 0 0\n", "has no faces"),
    ("points.off", "OFF\n2 0 0\n0 0 0\n1 0 0\n", "has no faces"),
    ("garbage.ply", "hello", "cannot read"),
    ("garbage.stl", "solid x\nfacet oops", "cannot read"),
    ("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "face index 0"),
    ("short.obj", "v 0 0\nf 1 1 1\n", "cannot read OBJ"),
    ("short.off", "OFF\n3 1 0\n0 0 0\n", "truncated"),
    ("noheader.off", "3 1 0\n0 0 0\n", "not an OFF file"),
    ("binary.off", "OFF BINARY\n", "binary OFF"),
])
def test_bad_files_raise_spharm_error(tmp_path, name, text, words):
    if text is not None:
        (tmp_path / name).write_text(text)
    with pytest.raises(sp.SpharmError, match=re.escape(words)):
        sp.load_mesh(tmp_path / name)


def test_a_folder_is_not_a_mesh(tmp_path):
    (tmp_path / "dir.ply").mkdir()
    with pytest.raises(sp.SpharmError, match="no such mesh file"):
        sp.load_mesh(tmp_path / "dir.ply")


def test_save_refuses_what_it_cannot_write(tmp_path):
    S, F = sp.icosphere(0)
    for path, V, G, words in [
        (tmp_path / "m.stl", S, F, "unknown mesh format"),
        (tmp_path / "no" / "m.ply", S, F, "does not exist"),
        (tmp_path / "m.ply", S * np.nan, F, "NaN"),
        (tmp_path / "m.obj", S, F + 12, "outside"),
    ]:
        with pytest.raises(sp.SpharmError, match=words):
            save_mesh(path, V, G)
        assert not path.exists()
