"""Regression tests of issue 12 ("trust"): every defect found by hostile probing, each asserting
the exact error type (SpharmError and its subclasses, never a bare ValueError, TypeError,
RuntimeError or MemoryError) and that the message names what to change."""
import struct

import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools import errors, formats
from spharm_tools.registration import RegistrationFoldError


def raises(exc, *words, match_all=True):
    """pytest.raises for `exc` whose message contains every word (case-insensitive)."""
    class Ctx:
        def __enter__(self):
            self.cm = pytest.raises(exc)
            self.info = self.cm.__enter__()
            return self.info

        def __exit__(self, *a):
            out = self.cm.__exit__(*a)
            msg = str(self.info.value).lower()
            missing = [w for w in words if w.lower() not in msg]
            assert not missing, f"message {msg!r} lacks {missing}"
            return out
    return Ctx()


# ------------------------------------------------------------- the error contract

def test_one_error_class_from_the_native_core():
    assert errors.SpharmError is sp.SpharmError and issubclass(sp.SpharmError, ValueError)
    assert issubclass(sp.MeshError, sp.SpharmError)
    assert issubclass(RegistrationFoldError, sp.SpharmError)
    assert sp.RegistrationFoldError is errors.RegistrationFoldError
    from spharm_tools import _native
    assert _native.SpharmError is sp.SpharmError  # the translator's class is the public one
    with raises(sp.SpharmError, "icosphere level", "0..10"):
        _native.icosphere(11)  # a C++ std::invalid_argument, straight from the core


# ------------------------------------------------------------- defect 1: R-HSTPS certificate

@pytest.fixture(scope="module")
def knight(shared_data):
    V, F = sp.load_mesh(shared_data / "meshes" / "knight_502.ply")
    S = sp.parameterize(V, F)
    idx = np.array([0, 50, 100, 200, 300, 400])
    c, s = np.cos(0.15), np.sin(0.15)
    Q = S[idx] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    Q[0] = Q[0] + 0.01 * np.cross(Q[0], [0, 0, 1])
    Q /= np.linalg.norm(Q, axis=1, keepdims=True)
    return V, F, S, idx, Q


def test_landmarks_in_another_order_never_return_an_uncertified_map(knight):
    V, F, S, idx, Q = knight
    try:
        r = sp.register_landmarks(S, F, idx, Q[[1, 4, 2, 3, 5, 0]])
    except RegistrationFoldError as e:
        # Refused: the pairs at fault are named, and the user is told what to check.
        assert e.pairs and all(0 <= i < j < 6 for i, j in e.pairs)
        assert "lm_ind_sphere[i] and lm_tpl_sphere[i]" in str(e)
        assert f"({e.pairs[0][0]}, {e.pairs[0][1]})" in str(e)
        assert e.result is not None and not e.result.certified
    else:
        # Returned: then it truly is a bijection (independently of the registration's own check).
        q = sp.parameterization_quality(V, F, r.sphere)
        assert q["bijective"] and q["flipped"] == 0
        assert abs(q["area_sum"] - 4 * np.pi) < 1e-6 and r.certified


def test_two_equal_target_landmarks_are_refused_naming_the_pair(knight):
    V, F, S, idx, Q = knight
    Q2 = Q.copy()
    Q2[4] = Q2[1]
    with raises(RegistrationFoldError, "template landmarks (1, 4) coincide", "lm_tpl_sphere") as e:
        sp.register_landmarks(S, F, idx, Q2)
    assert e.value.pairs == [(1, 4)]


def swapped_landmarks():
    """An icosphere and 10 random landmarks whose targets swap the first two: any single
    STPS warp of these folds the map."""
    S, F = sp.icosphere(3)
    rng = np.random.default_rng(0)
    P = rng.normal(size=(10, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    Q = P.copy()
    Q[[0, 1]] = P[[1, 0]]
    return S, F, P, Q


def test_the_paper_methods_without_fold_avoidance_raise_with_the_folded_result():
    S, F, P, Q = swapped_landmarks()
    with raises(RegistrationFoldError, "fold_free=True") as e:
        sp.register_landmarks(S, F, P, Q, "bstps", fold_free=False)
    r = e.value.result
    assert r.folded and r.costs["flipped"] > 0 and not np.isfinite(r.costs["adc_worst"])


def test_every_method_defaults_to_fold_free():
    from spharm_tools import _native
    assert _native.RegisterOptions().fold_free is True  # the one default, for every method


# ------------------------------------------------------------- defect 3: loaders trust no header

@pytest.fixture(scope="module")
def knight_ply(shared_data):
    raw = (shared_data / "meshes" / "knight_502.ply").read_bytes()
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    return raw[:end].decode("latin-1"), raw[end:]


def with_header(tmp_path, knight_ply, old, new, name="m.ply"):
    head, body = knight_ply
    assert old in head
    p = tmp_path / name
    p.write_bytes(head.replace(old, new).encode("latin-1") + body)
    return p


def test_ply_overcounting_vertices_is_refused_not_read_from_face_bytes(tmp_path, knight_ply):
    p = with_header(tmp_path, knight_ply, "element vertex 502", "element vertex 600")
    with raises(sp.SpharmError, str(p), "element 'face'", "byte offset"):
        sp.load_mesh(p)


@pytest.mark.parametrize("count", [40_000_000, 2**31 - 1])
def test_ply_huge_face_count_is_refused_before_allocation(tmp_path, knight_ply, count):
    p = with_header(tmp_path, knight_ply, "element face 1000", f"element face {count}")
    with raises(sp.SpharmError, str(p), f"element 'face' {count}", "bytes are left at byte offset"):
        sp.load_mesh(p)


def test_ply_undercounting_header_is_refused(tmp_path, knight_ply):
    p = with_header(tmp_path, knight_ply, "element face 1000", "element face 999")
    with raises(sp.SpharmError, str(p), "13 bytes after the last element", "too small"):
        sp.load_mesh(p)


def test_ascii_ply_counts_must_match_the_body(tmp_path):
    head = ("ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\n"
            "property float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n")
    body = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"
    ok = tmp_path / "ok.ply"
    ok.write_text(head.format(4, 4) + body)
    assert sp.load_mesh(ok)[1].shape == (4, 3)
    under = tmp_path / "under.ply"
    under.write_text(head.format(4, 3) + body)
    with raises(sp.SpharmError, str(under), "line 17", "too small"):  # the last body line
        sp.load_mesh(under)
    over = tmp_path / "over.ply"
    over.write_text(head.format(5, 4) + body)
    with raises(sp.SpharmError, str(over), "truncated", "element 'vertex' 5"):
        sp.load_mesh(over)


def test_obj_with_two_coordinates_is_refused_not_regrouped(tmp_path):
    p = tmp_path / "flat.obj"
    p.write_text("v 0 0\nv 1 0\nv 0 1\nv 1 1\nv 2 2\nv 3 3\nf 1 2 3\n")
    with raises(sp.SpharmError, str(p), "line 1", "2 coordinates", "expected 3"):
        sp.load_mesh(p)


def test_off_undercounting_header_is_refused(tmp_path):
    p = tmp_path / "under.off"
    p.write_text("OFF\n4 3 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n")
    with raises(sp.SpharmError, str(p), "line 10", "fix the counts"):
        sp.load_mesh(p)


def test_zero_byte_stl_names_the_file(tmp_path):
    p = tmp_path / "empty.stl"
    p.write_bytes(b"")
    with raises(sp.SpharmError, str(p), "empty"):
        sp.load_mesh(p)


def test_binary_stl_count_must_match_the_file_size(tmp_path):
    S, F = sp.icosphere(1)
    tris = S[F].astype("<f4")
    body = b"".join(b"\0" * 12 + t.tobytes() + b"\0\0" for t in tris)
    p = tmp_path / "s.stl"
    p.write_bytes(b"\0" * 80 + struct.pack("<I", len(F) + 5) + body)
    with raises(sp.SpharmError, str(p), f"announces {len(F) + 5} triangles"):
        sp.load_mesh(p)


# ------------------------------------------------------------- defect 4: long loops report

@pytest.mark.slow  # 1.4 s
def test_register_with_a_million_steps_reports_progress_and_cancels():
    # Two landmarks trading places with the local untangling off: one STPS folds, so the
    # fold-free search splits the warp, here up to 2^20 steps, which must stay cancellable.
    S, F, P, Q = swapped_landmarks()
    seen = []

    def progress(f):
        seen.append(f)
        return sum(x > 0.8 for x in seen) < 25  # cancel well inside the step loop

    with pytest.raises(sp.Cancelled):
        sp.register_landmarks(S, F, P, Q, "bstps", max_steps=2**20, repair_faces=0, progress=progress)
    inside = [x for x in seen if 0.8 < x < 0.95]
    assert len(inside) >= 24 and inside == sorted(inside)


# ------------------------------------------------------------- defect 5: error types

def test_degree_too_high_for_the_sampling_is_a_spharm_error():
    S, _ = sp.icosphere(1)
    with raises(sp.SpharmError, "degree"):
        sp.expand(S, S, 12)


def test_icosphere_level_out_of_range():
    with raises(sp.SpharmError, "level", "0..10"):
        sp.icosphere(11)


def test_numpy_integers_are_integers():
    V, F = sp.icosphere(np.int64(2))
    assert len(V) == 162
    assert len(sp.latlong_grid(np.int32(5), np.uint8(6))[0]) == 3 * 6 + 2
    C = sp.expand(V, V, np.int64(3), max_iter=np.int64(50))
    assert C.shape == (16, 3)
    assert sp.compression_ratio(np.int64(162), np.int16(3)) == pytest.approx(162 * 3 / (16 * 6))


@pytest.mark.parametrize("call, name", [
    (lambda: sp.icosphere(2**31), "level"),
    (lambda: sp.latlong_grid(5, 2**40), "n_phi"),
    (lambda: sp.expand(*[sp.icosphere(1)[0]] * 2, 2, max_iter=2**31), "max_iter"),
    (lambda: sp.expand(*[sp.icosphere(1)[0]] * 2, 2**31), "L"),
    (lambda: sp.register_landmarks(*sp.icosphere(2), [0, 5, 9], sp.icosphere(2)[0][[1, 6, 8]],
                                   top_k=2**33), "top_k"),
])
def test_integers_beyond_32_bits_name_the_argument(call, name):
    with raises(sp.SpharmError, name):
        call()


@pytest.mark.parametrize("answer", ["yes", 1, 0.5, [True]])
def test_progress_returning_a_non_bool_names_progress(answer):
    V, _ = sp.icosphere(2)
    with raises(sp.SpharmError, "progress", "True, False or None", repr(answer)):
        sp.expand(V, V, 4, method="cg", progress=lambda f: answer)


def test_progress_may_return_numpy_booleans_and_none():
    V, _ = sp.icosphere(2)
    sp.expand(V, V, 4, method="cg", progress=lambda f: np.bool_(True))
    with pytest.raises(sp.Cancelled):
        sp.expand(V, V, 4, method="cg", progress=lambda f: np.bool_(False))


def test_sph_harm_refuses_a_table_too_large_to_allocate():
    theta = np.linspace(0, np.pi, 1000)
    with raises(sp.SpharmError, "sph_harm", "GB", "fewer points"):
        sp.sph_harm(2000, theta, theta)


def test_zero_total_area_names_the_mesh():
    F = np.array([[0, 1, 2], [0, 2, 1]])
    flat = np.array([[0.0, 0, 0], [1, 1, 1], [2, 2, 2]])
    with raises(sp.SpharmError, "before mesh", "zero total area"):
        sp.distortion_costs(flat, np.eye(3), F)


def test_reconstruction_error_of_a_single_point_cloud_names_V():
    V = np.ones((4, 3))
    with raises(sp.SpharmError, "V has a zero-size bounding box"):
        sp.reconstruction_error(V, V + 1)


# ------------------------------------------------------------- defect 6: smaller defects

def needle_tetrahedron(height):
    """A closed tetrahedron-like mesh (genus 0) whose first face is a needle of that height."""
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, height, 0], [0.3, 0.3, 1]])
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]])
    return V, F


def test_needle_face_is_degenerate():
    V, F = needle_tetrahedron(1e-18)
    area = 0.5 * np.linalg.norm(np.cross(V[2] - V[0], V[1] - V[0]))
    assert 1e-19 < area < 1e-18
    with raises(sp.MeshError, "degenerate faces", "first at faces 0", "move their corners apart") as e:
        sp.check_mesh(V, F)
    assert e.value.defect == "degenerate_faces" and set(e.value.elements) == {0, 1, 2}
    with raises(sp.MeshError, "degenerate"):
        sp.parameterize(V, F)


@pytest.mark.parametrize("height", [0.0, 1e-18, 0.5])
def test_native_parameterize_refuses_what_check_mesh_refuses(height):
    # One validity rule on both sides: the C++ core, called without Python's check_mesh in
    # front of it, refuses a zero-area face (exact or needle) with check_mesh's own message,
    # and takes the mesh check_mesh takes.
    from spharm_tools import _native
    V, F = needle_tetrahedron(height)
    r = sp.mesh_facts(V, F)
    call = lambda: _native.parameterize(V, F.astype(np.int32), _native.ParameterizeOptions(),
                                        np.zeros((0, 3)), None)
    if r["defect"] == "none":
        S = call()
        assert sp.parameterization_quality(V, F, S)["bijective"]
    else:
        assert r["defect"] == "degenerate_faces"
        with pytest.raises(sp.SpharmError) as e:
            call()
        assert str(e.value) == r["message"]


def test_repeated_index_faces_have_their_own_name():
    V, F = needle_tetrahedron(0.5)
    F = np.vstack([F, [[0, 0, 1]]])
    with raises(sp.MeshError, "repeating a vertex index") as e:
        sp.check_mesh(V, F)
    assert e.value.defect == "repeated_index_faces"


def test_a_needle_in_the_costs_keeps_them_finite():
    # The small singular value of a needle's map no longer cancels to zero.
    V, F = needle_tetrahedron(1e-9)
    S = V - V.mean(axis=0)
    S /= np.linalg.norm(S, axis=1, keepdims=True)
    c = sp.distortion_costs(V, S, F)
    assert np.isfinite(c["ldc_avg"]) and c["ldc_avg"] > 1e3


def test_distortion_costs_takes_the_vertex_arrays_first():
    # (S_before, S_after, F), the house's (V, F) order; the old (F, before, after) call is
    # refused, not read with the roles swapped.
    V, F = sp.icosphere(1)
    assert sp.distortion_costs(V, V, F)["adc_avg"] == pytest.approx(1)
    with raises(sp.SpharmError, "S_before", "S_after", "must correspond"):
        sp.distortion_costs(F, V, V)


def test_huge_coordinates_are_refused_with_a_clear_message():
    V, F = sp.icosphere(1)
    with raises(sp.MeshError, "coordinates too large", "scale the mesh down") as e:
        sp.check_mesh(V * 1e300, F)
    assert e.value.defect == "coordinate_overflow"
    with raises(sp.MeshError, "coordinates too large"):
        sp.parameterize(V * 1e300, F)


def test_sph_harm_nan_theta_names_it():
    with raises(sp.SpharmError, "theta[1]", "nan"):
        sp.sph_harm(3, [0.1, np.nan], [0.0, 0.0])


# ------------------------------------------------------------- options: one default each

@pytest.mark.parametrize("struct, fn", [("ExpandOptions", sp.expand),
                                        ("ParameterizeOptions", sp.parameterize),
                                        ("RegisterOptions", sp.register_landmarks)])
def test_docstrings_show_the_native_defaults(struct, fn):
    from spharm_tools import _native, _validate
    d = _validate.option_defaults(getattr(_native, struct))
    assert d and all(f"{k}={v!r}" in fn.__doc__ for k, v in d.items() if k != "method")


def test_unknown_and_mistyped_options_name_the_option():
    V, _ = sp.icosphere(1)
    with raises(sp.SpharmError, "unknown option 'tolerance'", "max_iter"):
        sp.expand(V, V, 2, tolerance=1)
    with raises(sp.SpharmError, "irf_band", "integer"):
        sp.expand(V, V, 2, irf_band=2.5)
    with raises(sp.SpharmError, "unknown", "'fastest'"):
        sp.expand(V, V, 2, method="fastest")


def test_loader_module_keeps_one_dispatch():
    assert {"ply", "obj", "off", "stl"} <= set(formats.MESH_FORMATS)
