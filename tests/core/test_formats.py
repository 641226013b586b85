"""Interchange formats (spharm_tools.formats): round trips in every format, the coefficient
conventions against direct formulas, and refusals of malformed files by kind of error.
The checks on the real SPHARM-MAT / SPHARM-PDM / FreeSurfer files are in
test_formats_shared.py."""
import importlib.util

import numpy as np
import pytest
import scipy.io
import scipy.special

import spharm_tools.core as sp
from spharm_tools import formats
from spharm_tools.formats import gipl, neuroimaging, nrrdio, spharmmat, spharmpdm

V0, F0 = sp.icosphere(2)
RNG = np.random.default_rng(3)
V1 = V0 * (1 + 0.2 * RNG.random((len(V0), 1))) + [10.0, -3.0, 0.5]


def _real_surface_coefficients(L, rng):
    """C of a real surface: from random SPHARM-PDM real coefficients (our from_pdm)."""
    return spharmpdm.from_pdm(rng.normal(size=((L + 1) ** 2, 3)))


def _ylm_real_pdm(l, m, theta, phi):
    """SPHARM-PDM's real basis written out from its definition (scipy's associated Legendre
    with the Condon-Shortley phase and the (l-m)!/(l+m)! normalisation)."""
    N = np.sqrt((2 * l + 1) / (4 * np.pi) * scipy.special.factorial(l - abs(m))
                / scipy.special.factorial(l + abs(m)))
    P = scipy.special.lpmv(abs(m), l, np.cos(theta))
    return N * P * (np.cos(m * phi) if m >= 0 else np.sin(-m * phi))


# --- round trips ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["s.mat", "s.meta", "s.vtk", "s.vtu"])
def test_mesh_round_trip_exact(tmp_path, name):
    p = tmp_path / name
    sp.save_mesh(p, V1, F0)
    V, F = sp.load_mesh(p)
    np.testing.assert_array_equal(V, V1)
    np.testing.assert_array_equal(F, F0)
    assert V.dtype == np.float64 and F.dtype == np.int32


def test_freesurfer_and_gifti_store_float32(tmp_path):
    """GIfTI and FreeSurfer geometry hold float32 coordinates: the documented tolerance is the
    float32 rounding of each coordinate, faces exact."""
    for p in (tmp_path / "s.gii", tmp_path / "rh.pial", tmp_path / "surf.bin"):
        sp.save_mesh(p, V1, F0, format="freesurfer" if p.suffix == ".bin" else None)
        V, F = sp.load_mesh(p, format="freesurfer" if p.suffix == ".bin" else None)
        np.testing.assert_array_equal(V, V1.astype(np.float32).astype(np.float64))
        np.testing.assert_array_equal(F, F0)
    # nibabel reads what we wrote, the other way round
    import nibabel as nib
    Vn, Fn = nib.freesurfer.read_geometry(str(tmp_path / "rh.pial"))
    np.testing.assert_array_equal(Fn, F0)
    g = nib.load(str(tmp_path / "s.gii"))
    assert [nib.nifti1.intent_codes.label[d.intent] for d in g.darrays] == ["pointset", "triangle"]


@pytest.mark.skipif(importlib.util.find_spec("vtk") is None, reason="needs the vtk package for .vtp")
@pytest.mark.slow  # 1.5 s: imports vtk
def test_vtp_round_trip(tmp_path):
    sp.save_mesh(tmp_path / "s.vtp", V1, F0)
    V, F = sp.load_mesh(tmp_path / "s.vtp")
    np.testing.assert_array_equal(V, V1)
    np.testing.assert_array_equal(F, F0)


def test_vtk_legacy_polydata_written_by_hand(tmp_path):
    """A legacy ASCII POLYDATA file as VTK writes them (a quad and a triangle): fans in order."""
    p = tmp_path / "q.vtk"
    p.write_text("# vtk DataFile Version 3.0\nsquare\nASCII\nDATASET POLYDATA\n"
                 "POINTS 5 float\n0 0 0 1 0 0 1 1 0 0 1 0 0.5 0.5 1\n"
                 "POLYGONS 2 9\n4 0 1 2 3\n3 0 1 4\n")
    V, F = sp.load_mesh(p)
    assert V.shape == (5, 3) and V[4].tolist() == [0.5, 0.5, 1.0]
    np.testing.assert_array_equal(F, [[0, 1, 2], [0, 2, 3], [0, 1, 4]])


def test_coefficient_round_trips(tmp_path):
    C = _real_surface_coefficients(6, RNG)
    S = V0 / np.linalg.norm(V0, axis=1, keepdims=True)
    sp.save_coefficients(tmp_path / "x_des.mat", C, V=V1, F=F0, S=S)
    C2, info = sp.load_coefficients(tmp_path / "x_des.mat")
    np.testing.assert_array_equal(C2, C)
    assert info["format"] == "spharm-mat" and info["degree"] == 6 and not info["half_spectrum"]
    V, F = sp.load_mesh(tmp_path / "x_des.mat")
    np.testing.assert_array_equal(V, V1)
    np.testing.assert_array_equal(F, F0)
    # MATLAB's 1-based faces in the file itself
    assert scipy.io.loadmat(tmp_path / "x_des.mat")["faces"].min() == 1
    np.testing.assert_allclose(sp.load_sphere(tmp_path / "x_des.mat", V), S, rtol=0, atol=1e-15)

    sp.save_coefficients(tmp_path / "x.coef", C)
    C3, info = sp.load_coefficients(tmp_path / "x.coef")
    np.testing.assert_array_equal(C3, C)  # 17 digits and exact factors of 2
    assert info == {"format": "spharm-pdm", "degree": 6, "path": str(tmp_path / "x.coef")}


def test_pdm_convention_against_its_real_basis():
    """from_pdm matches SPHARM-PDM's real basis written from its definition: the surface of
    the real coefficients equals our complex reconstruction at the same unit vectors."""
    L = 5
    A = RNG.normal(size=((L + 1) ** 2, 3))
    C = spharmpdm.from_pdm(A)
    S = RNG.normal(size=(200, 3))
    S /= np.linalg.norm(S, axis=1, keepdims=True)
    theta, phi = np.arccos(S[:, 2]), np.arctan2(S[:, 1], S[:, 0])
    X = np.zeros((len(S), 3))
    for l in range(L + 1):
        X += np.outer(_ylm_real_pdm(l, 0, theta, phi), A[l * l])
        for m in range(1, l + 1):
            X += np.outer(_ylm_real_pdm(l, m, theta, phi), A[l * l + 2 * m - 1])
            X += np.outer(_ylm_real_pdm(l, -m, theta, phi), A[l * l + 2 * m])
    np.testing.assert_allclose(sp.reconstruct(C, S), X, atol=1e-12)
    np.testing.assert_array_equal(spharmpdm.to_pdm(C), A)


def test_spharmmat_half_spectrum_is_completed():
    """A half spectrum (m < 0 rows zero, m > 0 rows a_cos + i a_sin) reads as the SPHARM-PDM
    coefficients it holds."""
    A = RNG.normal(size=(16, 3))
    half = np.zeros((16, 3), complex)
    for l in range(4):
        half[l * l + l] = A[l * l]
        for m in range(1, l + 1):
            half[l * l + l + m] = A[l * l + 2 * m - 1] + 1j * A[l * l + 2 * m]
    C, was_half = spharmmat.from_spharmmat(half)
    assert was_half
    np.testing.assert_allclose(C, spharmpdm.from_pdm(A), atol=1e-15)
    full = _real_surface_coefficients(3, RNG)
    C, was_half = spharmmat.from_spharmmat(full)
    assert not was_half
    np.testing.assert_array_equal(C, full)
    np.testing.assert_array_equal(spharmmat.to_spharmmat(C), full)


@pytest.mark.parametrize("ext", [".nii", ".nii.gz", ".nrrd", ".gipl", ".mat"])
def test_label_image_round_trips(tmp_path, ext):
    mask = RNG.random((6, 5, 4)) < 0.5
    A = np.diag([0.5, 0.75, 1.25, 1.0])
    A[:3, 3] = [10.0, -2.0, 3.5]
    writer = {".nii": neuroimaging, ".nii.gz": neuroimaging, ".nrrd": nrrdio, ".gipl": gipl,
              ".mat": spharmmat}[ext]
    p = tmp_path / f"seg{ext}"
    writer.write_image(p, mask, A)
    m2, A2 = sp.load_segmentation(p)
    np.testing.assert_array_equal(m2, mask)
    np.testing.assert_allclose(A2, A, rtol=0, atol=1e-12 if ext != ".nii" and ext != ".nii.gz"
                               else 1e-6)  # NIfTI stores the affine as float32


def test_segmentation_label_choice(tmp_path):
    data = np.zeros((5, 5, 5), np.int16)
    data[1:3, 1:3, 1:3] = 3
    data[3, 3, 3] = 7
    import nibabel as nib
    nib.save(nib.Nifti1Image(data, np.eye(4)), str(tmp_path / "lab.nii.gz"))
    m, _ = sp.load_segmentation(tmp_path / "lab.nii.gz", label=3)
    assert m.sum() == 8 and m.dtype == bool
    m, _ = sp.load_segmentation(tmp_path / "lab.nii.gz")
    assert m.sum() == 9
    with pytest.raises(sp.SpharmError, match=r"no voxel with label 5; labels present: 0, 3, 7"):
        sp.load_segmentation(tmp_path / "lab.nii.gz", label=5)


def test_nrrd_lps_header_turns_to_ras(tmp_path):
    """A Slicer-style NRRD (left-posterior-superior): its x and y world axes flip sign."""
    import nrrd
    data = np.zeros((3, 4, 5), np.uint8)
    data[1, 2, 3] = 1
    D = np.array([[0.5, 0, 0], [0, 0.5, 0], [0, 0, 2.0]])
    nrrd.write(str(tmp_path / "s.nrrd"), data, {"space": "left-posterior-superior",
                                                "space directions": D, "space origin": [1, 2, 3]})
    m, A = sp.load_segmentation(tmp_path / "s.nrrd")
    assert m[1, 2, 3] and m.sum() == 1
    world_lps = np.array([1, 2, 3]) + D.T @ [1, 2, 3]
    np.testing.assert_allclose(A @ [1, 2, 3, 1], np.r_[world_lps * [-1, -1, 1], 1])


# --- refusals --------------------------------------------------------------------------------

def _truncate(p, keep):
    b = p.read_bytes()
    p.write_bytes(b[:int(len(b) * keep)])


@pytest.mark.parametrize("name", ["s.mat", "s.meta", "s.vtk", "lh.white", "s.gii"])
def test_truncated_meshes_refused(tmp_path, name):
    p = tmp_path / name
    sp.save_mesh(p, V1, F0)
    _truncate(p, 0.6)
    before = p.read_bytes()
    with pytest.raises(sp.SpharmError, match=name.replace(".", r"\.")):
        sp.load_mesh(p)
    assert p.read_bytes() == before  # the reader changes nothing


@pytest.mark.parametrize("name,what", [
    ("x.coef", "truncated or malformed at coefficient"),
    ("x_des.mat", r"x_des\.mat"),
])
def test_truncated_coefficients_refused(tmp_path, name, what):
    p = tmp_path / name
    sp.save_coefficients(p, _real_surface_coefficients(4, RNG))
    _truncate(p, 0.5)
    with pytest.raises(sp.SpharmError, match=what):
        sp.load_coefficients(p)


@pytest.mark.parametrize("ext,what", [(".gipl", "truncated"), (".nrrd", r"s\.nrrd"),
                                      (".nii", r"s\.nii"), (".mat", r"s\.mat")])
def test_truncated_images_refused(tmp_path, ext, what):
    p = tmp_path / f"s{ext}"
    mod = {".gipl": gipl, ".nrrd": nrrdio, ".nii": neuroimaging, ".mat": spharmmat}[ext]
    mod.write_image(p, RNG.random((8, 8, 8)) < 0.5, np.eye(4))
    _truncate(p, 0.7)
    with pytest.raises(sp.SpharmError, match=what):
        sp.load_segmentation(p)


@pytest.mark.parametrize("name", ["junk.mat", "junk.gii", "junk.gipl", "junk.nrrd", "junk.coef",
                                  "junk.meta", "junk.nii", "lh.junk"])
def test_wrong_type_refused(tmp_path, name):
    """A file of another kind under the extension: refused naming the file."""
    p = tmp_path / name
    p.write_text("this is not a " + name + " file\n" * 40)
    load = sp.load_coefficients if name.endswith(".coef") else \
        sp.load_segmentation if name.endswith((".gipl", ".nrrd", ".nii")) else sp.load_mesh
    with pytest.raises(sp.SpharmError, match=name.replace(".", r"\.")):
        load(p)


def test_wrong_content_refused(tmp_path):
    # a _bim file is not a coefficient file, nor a mesh
    p = tmp_path / "a_bim.mat"
    spharmmat.write_image(p, np.ones((2, 2, 2)), np.eye(4))
    with pytest.raises(sp.SpharmError, match=r"a_bim\.mat has no variable 'fvec'"):
        sp.load_coefficients(p)
    with pytest.raises(sp.SpharmError, match=r"no variable 'vertices'"):
        sp.load_mesh(p)
    with pytest.raises(sp.SpharmError, match=r"no variable 'sph_verts'"):
        sp.load_sphere(p)
    # a mesh is not an image
    sp.save_mesh(tmp_path / "m.mat", V1, F0)
    with pytest.raises(sp.SpharmError, match=r"no variable 'bim'"):
        sp.load_segmentation(tmp_path / "m.mat")
    # a GIfTI of data values, not a surface
    import nibabel as nib
    g = nib.gifti.GiftiImage(darrays=[nib.gifti.GiftiDataArray(np.zeros(5, np.float32))])
    nib.save(g, str(tmp_path / "f.gii"))
    with pytest.raises(sp.SpharmError, match="not a GIfTI surface"):
        sp.load_mesh(tmp_path / "f.gii")


def test_wrong_dimensions_refused(tmp_path):
    scipy.io.savemat(tmp_path / "v2.mat", {"vertices": np.zeros((4, 2)), "faces": [[1, 2, 3]]})
    with pytest.raises(sp.SpharmError, match=r"'vertices' must be an \(N, 3\) array"):
        sp.load_mesh(tmp_path / "v2.mat")
    scipy.io.savemat(tmp_path / "f0.mat", {"vertices": np.zeros((4, 3)), "faces": [[0, 1, 2]]})
    with pytest.raises(sp.SpharmError, match="1-based"):
        sp.load_mesh(tmp_path / "f0.mat")
    scipy.io.savemat(tmp_path / "c.mat", {"fvec": np.zeros((10, 3), complex)})
    with pytest.raises(sp.SpharmError, match="10 rows, not a square"):
        sp.load_coefficients(tmp_path / "c.mat")
    (tmp_path / "c.coef").write_text("{ 10,{1, 2, 3}}")
    with pytest.raises(sp.SpharmError, match="10 coefficient triples, not a square"):
        sp.load_coefficients(tmp_path / "c.coef")
    (tmp_path / "c4.coef").write_text("{ 4,{1, 2, 3},{1, 2, 3},{1, 2},{1, 2, 3}}")
    with pytest.raises(sp.SpharmError, match="at coefficient 2 of 4"):
        sp.load_coefficients(tmp_path / "c4.coef")
    import nibabel as nib
    nib.save(nib.Nifti1Image(np.ones((3, 3, 3, 2), np.uint8), np.eye(4)), str(tmp_path / "4d.nii"))
    with pytest.raises(sp.SpharmError, match="4-D image"):
        sp.load_segmentation(tmp_path / "4d.nii")
    sp.save_mesh(tmp_path / "s.meta", V1, F0)
    text = (tmp_path / "s.meta").read_text()
    (tmp_path / "q.meta").write_text(text.replace("CellType = TRI", "CellType = QUAD"))
    with pytest.raises(sp.SpharmError, match=r"q\.meta.*only triangle meshes"):
        sp.load_mesh(tmp_path / "q.meta")
    lines = text.splitlines()
    lines[-1] = f"{len(F0) - 1} 0 1 {len(V1) + 5}"
    (tmp_path / "b.meta").write_text("\n".join(lines) + "\n")
    with pytest.raises(sp.SpharmError, match=r"b\.meta: cell .* names a point id"):
        sp.load_mesh(tmp_path / "b.meta")
    S = V0 / np.linalg.norm(V0, axis=1, keepdims=True)
    sp.save_mesh(tmp_path / "sph.meta", S, F0)
    with pytest.raises(sp.SpharmError, match=r"maps 162 points but the surface V has 3 vertices"):
        sp.load_sphere(tmp_path / "sph.meta", V=np.zeros((3, 3)))
    with pytest.raises(sp.SpharmError, match="not a spherical map"):
        sp.load_sphere(tmp_path / "s.meta")  # a surface, not a sphere


def test_writers_refuse_without_writing(tmp_path):
    C = _real_surface_coefficients(3, RNG)
    C[5, 0] += 1j  # no longer a real surface
    with pytest.raises(sp.SpharmError, match="not the expansion of a real surface"):
        sp.save_coefficients(tmp_path / "x.coef", C)
    assert not (tmp_path / "x.coef").exists()
    with pytest.raises(sp.SpharmError, match="not a square"):
        sp.save_coefficients(tmp_path / "y.mat", np.zeros((5, 3)))
    assert not (tmp_path / "y.mat").exists()
    with pytest.raises(sp.SpharmError, match="unknown coefficient format"):
        sp.save_coefficients(tmp_path / "y.txt", C)
    with pytest.raises(sp.SpharmError, match="unknown mesh format '.xyz'"):
        sp.save_mesh(tmp_path / "y.xyz", V1, F0)
    with pytest.raises(sp.SpharmError, match="folder"):
        sp.save_mesh(tmp_path / "no" / "y.gii", V1, F0)
    with pytest.raises(sp.SpharmError, match="no such mesh file"):
        sp.load_mesh(tmp_path / "missing.gii")
    with pytest.raises(sp.SpharmError, match="axis-aligned"):
        gipl.write_image(tmp_path / "r.gipl", np.ones((2, 2, 2)), np.array(
            [[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]))
    assert not (tmp_path / "r.gipl").exists()
    assert formats.MESH_FORMATS and formats.IMAGE_FORMATS and formats.COEFFICIENT_FORMATS


def test_vtk_legacy_polydata_binary_by_hand(tmp_path):
    """Legacy BINARY POLYDATA, classic counts-first cells, big-endian, with point data after."""
    P = V1[:4]
    cells = np.array([3, 0, 1, 2, 3, 0, 2, 3], ">i4")
    raw = (b"# vtk DataFile Version 3.0\nx\nBINARY\nDATASET POLYDATA\nPOINTS 4 double\n"
           + P.astype(">f8").tobytes() + b"\nPOLYGONS 2 8\n" + cells.tobytes()
           + b"\nPOINT_DATA 4\nSCALARS s float 1\nLOOKUP_TABLE default\n"
           + np.zeros(4, ">f4").tobytes())
    (tmp_path / "b.vtk").write_bytes(raw)
    V, F = sp.load_mesh(tmp_path / "b.vtk")
    np.testing.assert_array_equal(V, P)
    np.testing.assert_array_equal(F, [[0, 1, 2], [0, 2, 3]])
    (tmp_path / "t.vtk").write_bytes(raw[:len(raw) // 2])
    with pytest.raises(sp.SpharmError, match=r"t\.vtk.*truncated"):
        sp.load_mesh(tmp_path / "t.vtk")


@pytest.mark.skipif(importlib.util.find_spec("vtk") is None, reason="needs the vtk package")
def test_vtk_legacy_polydata_written_by_vtk(tmp_path):
    """VTK's own legacy writer (5.1 OFFSETS/CONNECTIVITY layout), ASCII and binary."""
    import vtk
    from vtk.util import numpy_support as ns
    pts = vtk.vtkPoints()
    pts.SetData(ns.numpy_to_vtk(V1, deep=True))
    cells = vtk.vtkCellArray()
    for f in F0:
        cells.InsertNextCell(3, [int(i) for i in f])
    pd = vtk.vtkPolyData()
    pd.SetPoints(pts)
    pd.SetPolys(cells)
    for binary in (False, True):
        w = vtk.vtkPolyDataWriter()
        w.SetFileName(str(tmp_path / f"w{binary}.vtk"))
        w.SetInputData(pd)
        w.SetFileTypeToBinary() if binary else w.SetFileTypeToASCII()
        w.Write()
        V, F = sp.load_mesh(tmp_path / f"w{binary}.vtk")
        np.testing.assert_allclose(V, V1, rtol=1e-15 if binary else 1e-5)
        np.testing.assert_array_equal(F, F0)


def test_mutated_files_raise_only_spharm_error(tmp_path):
    """Random byte changes, cuts and insertions in a valid file of every format: each read
    either returns or raises SpharmError, never another exception."""
    rng = np.random.default_rng(11)
    mask = rng.random((5, 5, 5)) < 0.5
    made = []
    for name in ("a.mat", "a.meta", "a.vtk", "a.vtu", "lh.white", "a.gii"):
        sp.save_mesh(tmp_path / name, V1, F0)
        made.append((name, sp.load_mesh))
    sp.save_mesh(tmp_path / "p.meta", V0, F0)
    made.append(("p.meta", sp.load_sphere))
    sp.save_coefficients(tmp_path / "c.coef", _real_surface_coefficients(3, rng))
    sp.save_coefficients(tmp_path / "c.mat", _real_surface_coefficients(3, rng))
    made += [("c.coef", sp.load_coefficients), ("c.mat", sp.load_coefficients)]
    for name, mod in (("s.gipl", gipl), ("s.nrrd", nrrdio), ("s.nii", neuroimaging),
                      ("s_bim.mat", spharmmat)):
        mod.write_image(tmp_path / name, mask, np.eye(4))
        made.append((name, sp.load_segmentation))
    for name, load in made:
        raw = (tmp_path / name).read_bytes()
        out = tmp_path / ("lh.mutant" if name.startswith("lh.") else "m_" + name)
        for _ in range(12):
            b = bytearray(raw)
            i = int(rng.integers(len(b)))
            kind = rng.integers(3)
            if kind == 0:
                b[i] = int(rng.integers(256))
            elif kind == 1:
                b = b[:i]
            else:
                b[i:i] = rng.integers(0, 256, int(rng.integers(1, 16))).astype(np.uint8).tobytes()
            out.write_bytes(bytes(b))
            try:
                load(out)
            except sp.SpharmError:
                pass
