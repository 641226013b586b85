"""Scripting API of the Blender add-on: the pipeline on bpy objects, for users' own scripts.

    import spharm_tools.blender.api as spb
    spb.check(obj)                                   # raises MeshError naming the defect
    spb.parameterize(obj)                            # or spb.set_sphere(obj, S) / sphere_from_object;
                                                     # any mesh: proxy="auto" (a genus-0 proxy's map)
    spb.expand(obj, 15)                              # coefficients stored on obj.data
    rec = spb.reconstruct(obj, 8, sampling="icosphere", level=4)   # a new object
    spb.register(ind, tpl, method="r-hstps", prefix="LM_")
    m = spb.morph(tpl, ind, frame_start=1, frame_end=60, intermediate_degrees=(3, 6))
    m = spb.morph(tpl, ind, on_template=True)        # shape keys on a copy of tpl's own mesh

Every function leaves the geometry of the objects it is given unchanged: it adds point
attributes and custom properties (see `storage`) or creates new objects. Errors a user can
fix raise `spharm_tools.errors.SpharmError` (MeshError for unusable meshes).

The long steps (parameterize, expand, register) are also `Job` classes: the constructor reads
Blender data, `run(progress)` only computes (safe in a worker thread), `finish(result)` writes
back. The operators use them so the UI can run them in the background and cancel them.
"""
import bpy
import numpy as np

from .. import core as sp
from .. import expansion, proxy as _proxy, registration
from ..errors import SpharmError
from ..population import pipeline
from ..population.manifest import LANDMARK_PREFIX as DEFAULT_PREFIX
from ..sh_rotation import rotate_coefficients
from . import mesh_io, morph as _morph, storage

REGISTRATION_METHODS = ("object",) + registration.METHODS  # object: the similarity fit alone
SAMPLINGS = ("icosphere", "latlong")

# The add-on's defaults (these functions, the panel's properties and batch.py read them):
# degree and icosphere level as a cohort's, the expansion and registration methods the core's.
DEFAULTS = dict(
    degree=pipeline.DEFAULTS["degree"],
    expand_method=expansion.DEFAULT_METHOD,
    proxy=_proxy.DEFAULT_PROXY,
    register=registration.DEFAULT_METHOD,
    sampling="icosphere",
    level=pipeline.DEFAULTS["level"],
    n_theta=64,   # latitude-longitude grid: rows
    n_phi=128,    # and columns
)
_D = DEFAULTS


def int_list(text, what="degrees"):
    """[ints] of a comma-separated string such as "3, 6, 10" (SpharmError otherwise)."""
    try:
        return [int(t) for t in str(text).replace(" ", "").split(",") if t]
    except ValueError:
        raise SpharmError(f"{what} must be comma-separated integers, got {text!r}") from None


def _mesh(obj):
    if obj is None or getattr(obj, "type", None) != 'MESH':
        raise SpharmError(f"{getattr(obj, 'name', obj)!r} is not a mesh object: select a mesh")
    return mesh_io.mesh_arrays(obj)


def _sphere(obj, registered=False):
    name = storage.SPHERE_REGISTERED if registered else storage.SPHERE
    S = storage.load_sphere(obj.data, name)
    if S is None:
        step = "Register it" if registered else "Parameterize it (or set its sphere map)"
        raise SpharmError(f"{obj.name} has no sphere map ({name} attribute): {step} first")
    return S


def coefficients(obj, registered=False):
    """(C, meta) stored on obj; SpharmError if missing or stale (vertex count changed)."""
    key = storage.COEFFS_REGISTERED if registered else storage.COEFFS
    C, meta = storage.load_coefficients(obj.data, key)
    if C is None:
        step = "Register it" if registered else "Expand it"
        raise SpharmError(f"{obj.name} has no SPHARM coefficients ({key}): {step} first")
    if meta.get("n_vertices", len(obj.data.vertices)) != len(obj.data.vertices):
        raise SpharmError(f"{obj.name}'s coefficients were fitted on {meta['n_vertices']} vertices, "
                          f"it now has {len(obj.data.vertices)}: parameterize and expand it again")
    return C, meta


# --- step 1: mesh check -------------------------------------------------------------------

def check(obj):
    """Raise MeshError (with .defect and .elements) if obj cannot be used; record the verdict
    in obj.data["spharm_check"]."""
    V, F, _ = _mesh(obj)
    try:
        sp.check_mesh(V, F)
    except sp.MeshError as e:
        obj.data[storage.CHECK] = str(e)
        raise
    obj.data[storage.CHECK] = "ok"


def defect_elements(obj, err):
    """Vertex indices of a MeshError's elements on obj (the core always names vertices), for
    selection in Edit Mode."""
    elements = np.asarray(getattr(err, "elements", []), dtype=np.int64).ravel()
    return elements[(elements >= 0) & (elements < len(obj.data.vertices))]


# --- step 2: parameterization -----------------------------------------------------------

def map_quality(V, F, S):
    """Quality figures of a sphere map (the paper's ADC/LDC, flips, bijectivity) as a dict."""
    return dict(sp.parameterization_quality(V, F, S))


def proxy_report(report):
    """A proxy report as flat numbers and strings (positions as counts and text), for storage."""
    out = {k: v for k, v in report.items() if not isinstance(v, list)}
    for k in ("handles_cut", "bridges", "parts_dropped"):
        pts = report.get(k, [])
        out[k] = len(pts)
        out[k + "_at"] = "; ".join("(" + ", ".join(f"{x:.3g}" for x in p) + ")" for p in pts[:10])
    return out


class ParameterizeJob:
    """The sphere map of obj by sp.sphere_map: its own certified map, or (proxy "auto" on a mesh
    that fails the check or is very large, or "always") a genus-0 proxy's map carried to its
    vertices; the proxy's report is stored with the map."""

    def __init__(self, obj, method=None, proxy=_D["proxy"], resolution=None, **options):
        self.obj, self.method, self.proxy, self.options = obj, method, proxy, options
        self.resolution = resolution or None
        self.V, self.F, _ = _mesh(obj)

    def run(self, progress=None):
        kwargs = dict(self.options)
        if self.method:
            kwargs["method"] = self.method
        S, p = sp.sphere_map(self.V, self.F, proxy=self.proxy, progress=progress,
                             resolution=self.resolution, **kwargs)
        if p is None:
            return np.asarray(S), map_quality(self.V, self.F, S), None
        quality = map_quality(p.V, p.F, p.S)  # the proxy's own map is the certified one
        quality.update(proxy=1, transfer_folded=p.report["transfer_folded"])
        return np.asarray(S), quality, p

    def finish(self, result):
        S, quality, p = result
        set_sphere(self.obj, S, quality=quality)
        if p is not None:
            storage.save_dict(self.obj.data, storage.PROXY, proxy_report(p.report))
            self.obj.data[storage.PROXY_MESH] = {"V": p.V.ravel().tolist(), "F": p.F.ravel().tolist(),
                                                 "S": p.S.ravel().tolist()}
        return S, quality


def _proxy_mesh(obj):
    """(V, F, S) of the genus-0 proxy obj's map came through, or None."""
    g = obj.data.get(storage.PROXY_MESH)
    if g is None:
        return None
    return (np.array(g["V"], dtype=np.float64).reshape(-1, 3), np.array(g["F"], dtype=np.int32).reshape(-1, 3),
            np.array(g["S"], dtype=np.float64).reshape(-1, 3))


def parameterize(obj, method=None, progress=None, proxy=_D["proxy"], resolution=None, **options):
    """Spherical parameterization of obj (sp.sphere_map with `proxy` and the proxy's
    `resolution`); stores it, its quality figures and, for a proxy's map, the proxy's report.
    Returns (S, quality dict)."""
    job = ParameterizeJob(obj, method, proxy, resolution, **options)
    return job.finish(job.run(progress))


class ProxyJob:
    """The genus-0 proxy of obj (sp.genus0_proxy) as a new wire object over it."""

    def __init__(self, obj, resolution=None):
        self.obj, self.resolution = obj, resolution
        self.V, self.F, _ = _mesh(obj)

    def run(self, progress=None):
        return sp.genus0_proxy(self.V, self.F, self.resolution, progress=progress)

    def finish(self, p):
        return proxy_object(self.obj, p)


def proxy_object(obj, p, collection=None):
    """A wire object of the proxy p over obj (same transform, drawn in front), carrying the
    report; obj records the report too. An earlier proxy object of obj is replaced."""
    name = obj.name + "_proxy"
    old = bpy.data.objects.get(name)
    if old is not None and old.get("spharm_proxy_of") == obj.name:
        bpy.data.objects.remove(old)
    out = mesh_io.new_mesh_object(name, p.V, p.F, collection)
    out.matrix_world = obj.matrix_world.copy()
    out.display_type = 'WIRE'
    out.show_in_front = True
    out.hide_select = True
    out["spharm_proxy_of"] = obj.name
    report = proxy_report(p.report)
    storage.save_dict(out.data, storage.PROXY, report)
    storage.save_dict(obj.data, storage.PROXY, report)
    return out


def set_sphere(obj, S, quality=None):
    """Store a sphere map S (N, 3; rows are normalised) on obj; computes its quality figures
    unless given. Invalidates coefficients fitted on an earlier map."""
    V, F, _ = _mesh(obj)
    S = np.asarray(S, dtype=np.float64)
    if S.shape != V.shape:
        raise SpharmError(f"a sphere map for {obj.name} needs {len(V)} rows, got {S.shape}")
    r = np.linalg.norm(S, axis=1, keepdims=True)
    if np.any(r == 0) or not np.all(np.isfinite(S)):
        raise SpharmError("the sphere map has zero or non-finite rows")
    S = S / r
    me = obj.data
    storage.save_sphere(me, S)
    storage.save_dict(me, storage.QUALITY, quality if quality is not None else map_quality(V, F, S))
    for key in (storage.COEFFS, storage.COEFFS_REGISTERED, storage.REGISTRATION, storage.PROXY,
                storage.PROXY_MESH):
        me.pop(key, None)
    if storage.SPHERE_REGISTERED in me.attributes:
        me.attributes.remove(me.attributes[storage.SPHERE_REGISTERED])
    return S


def sphere_from_object(obj, source):
    """Use the vertex positions of `source` (same vertex count and order, e.g. a reference
    sphere imported from a file; centred at its origin, any radius), normalised, as obj's map."""
    V, _, _ = _mesh(obj)
    Vs, _, _ = _mesh(source)
    if len(Vs) != len(V):
        raise SpharmError(f"{source.name} has {len(Vs)} vertices, {obj.name} has {len(V)}: "
                          "a sphere map must correspond vertex by vertex")
    return set_sphere(obj, Vs)


def sphere_object(obj, registered=False, collection=None):
    """A new object showing obj's sphere map: a copy of its mesh with vertices on the unit
    sphere (n-gons, UVs and attributes kept), at obj's location."""
    S = _sphere(obj, registered)
    if obj.data.shape_keys is not None:
        raise SpharmError(f"{obj.name} has shape keys: show the map of a mesh without them")
    me = obj.data.copy()
    me.name = obj.name + ("_sphere_registered" if registered else "_sphere")
    mesh_io.set_coords(me, S)
    out = _new_object(me.name, me, collection)
    out.location = obj.matrix_world.translation
    return out


def _template_copy(tpl, name, collection=None):
    """A copy of the template object with a copy of its mesh (everything on it kept)."""
    out = tpl.copy()
    out.data = tpl.data.copy()
    out.name = out.data.name = name
    out.animation_data_clear()
    (collection or bpy.context.collection).objects.link(out)
    return out


def _new_object(name, mesh, collection=None):
    out = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.collection).objects.link(out)
    return out


# --- step 3: expansion ------------------------------------------------------------------

class ExpandJob:
    def __init__(self, obj, degree, method=_D["expand_method"], registered=False, **options):
        self.obj, self.degree, self.method, self.registered = obj, int(degree), method, registered
        self.options = options
        self.V, _, _ = _mesh(obj)
        if registered:  # fitted on the object-space-aligned surface stored by register()
            reg = storage.load_dict(obj.data, storage.REGISTRATION)
            if "matrix" in reg:
                self.V = _apply(np.array(reg["matrix"]).reshape(4, 4), self.V)
        self.S = _sphere(obj, registered)

    def run(self, progress=None):
        return sp.expand(self.V, self.S, self.degree, self.method, progress=progress,
                         return_info=True, **self.options)

    def finish(self, result):
        C, info = result
        key = storage.COEFFS_REGISTERED if self.registered else storage.COEFFS
        storage.save_coefficients(self.obj.data, C, key, method=str(info.get("method", self.method)),
                                  sphere=storage.SPHERE_REGISTERED if self.registered else storage.SPHERE)
        return C


def expand(obj, degree, method=_D["expand_method"], progress=None, registered=False, **options):
    """SPHARM coefficients of obj up to `degree` on its sphere map (the registered map with
    registered=True), stored on obj.data. Options go to spharm_tools.core.expand. Returns C."""
    job = ExpandJob(obj, degree, method, registered, **options)
    return job.finish(job.run(progress))


# --- step 4: reconstruction -------------------------------------------------------------

def sampling_mesh(sampling=_D["sampling"], level=_D["level"], n_theta=_D["n_theta"], n_phi=_D["n_phi"]):
    """(S2, F2) unit-sphere sampling: an icosphere of `level` or an n_theta x n_phi grid."""
    if sampling == "icosphere":
        return sp.icosphere(int(level))
    if sampling == "latlong":
        return sp.latlong_grid(int(n_theta), int(n_phi))
    raise SpharmError(f"unknown sampling {sampling!r}: choose one of {', '.join(SAMPLINGS)}")


def reconstruct(obj, degree=None, sampling=_D["sampling"], level=_D["level"], n_theta=_D["n_theta"],
                n_phi=_D["n_phi"], registered=False, name=None, collection=None, prefix=DEFAULT_PREFIX):
    """A new object: obj's surface rebuilt from its coefficients truncated at `degree`
    (default: the expansion degree) on a sampling mesh. The new object carries its sphere map,
    the truncated coefficients and obj's landmark groups (each on the sampling vertex nearest
    to it on the sphere), so every step works on it again."""
    C, meta = coefficients(obj, registered)
    L = int(meta["degree"])
    degree = L if degree is None else int(degree)
    if not 0 <= degree <= L:
        raise SpharmError(f"degree {degree} must be in 0..{L} (the expansion degree of {obj.name})")
    S2, F2 = sampling_mesh(sampling, level, n_theta, n_phi)
    R = sp.reconstruct(C, S2, degree)
    out = mesh_io.new_mesh_object(name or f"{obj.name}_L{degree}", R, F2, collection)
    out.matrix_world = obj.matrix_world.copy()
    _store_result(out, S2, C[: (degree + 1) ** 2], meta, source=obj.name)
    _transfer_landmarks(obj, _sphere(obj, registered), out, S2, prefix)
    return out


def _transfer_landmarks(src, S_src, dst, S2, prefix):
    """Landmark groups of src, put on the vertex of dst (sphere points S2) nearest each one."""
    groups = mesh_io.landmark_groups(src, prefix)
    if groups:
        P = _landmark_points(groups, S_src, True)
        for (name, _, _), k in zip(groups, np.argmax(P @ S2.T, axis=1)):
            dst.vertex_groups.new(name=name).add([int(k)], 1.0, 'REPLACE')


def _store_result(out, S2, C, meta, source):
    storage.save_sphere(out.data, S2)
    storage.save_coefficients(out.data, C, method=str(meta.get("method", "")), sphere=storage.SPHERE,
                              source=source)


# --- step 5: landmarks and registration ------------------------------------------------

def landmarks(obj, prefix=DEFAULT_PREFIX):
    """Landmark names of obj: its vertex groups named `prefix`..., in natural order
    (LM_2 before LM_10). A group may hold one vertex (usual) or several (weighted mean)."""
    return [g[0] for g in mesh_io.landmark_groups(obj, prefix)]


def _landmark_points(groups, X, unit):
    """Positions of mesh_io.landmark_groups on X (the core averages each group)."""
    return sp.landmark_points(X, [(ix, w) for _, ix, w in groups], on_sphere=unit,
                              names=[n for n, _, _ in groups])


def _apply(M, V):
    return V @ M[:3, :3].T + M[:3, 3]


def _check_template(tpl, ind):
    if tpl is None or tpl == ind:
        raise SpharmError("pick a Template object other than the individual (the active object)")


class RegisterJob:
    """Object-space alignment of ind's landmarks to tpl's (similarity), then, unless
    method='object', spherical registration of ind's map so its landmarks meet tpl's, then
    expansion of the aligned individual on the registered map at the template's degree."""

    def __init__(self, ind, tpl, method=_D["register"], prefix=DEFAULT_PREFIX, degree=None,
                 expand_method=_D["expand_method"]):
        if method not in REGISTRATION_METHODS:
            raise SpharmError(f"unknown registration {method!r}: one of {', '.join(REGISTRATION_METHODS)}")
        _check_template(tpl, ind)
        self.ind, self.tpl, self.method, self.expand_method = ind, tpl, method, expand_method
        self.V, self.F, _ = _mesh(ind)
        self.S = _sphere(ind)
        Vt, _, _ = _mesh(tpl)
        St = _sphere(tpl)
        gi, gt = mesh_io.landmark_groups(ind, prefix), mesh_io.landmark_groups(tpl, prefix)
        ni, nt = [g[0] for g in gi], [g[0] for g in gt]
        if ni != nt:
            raise SpharmError(
                f"landmark names differ: only on {ind.name}: {sorted(set(ni) - set(nt)) or '-'}; "
                f"only on {tpl.name}: {sorted(set(nt) - set(ni)) or '-'} (prefix {prefix!r})")
        if len(ni) < 3:
            raise SpharmError(f"{len(ni)} landmarks named {prefix}*: registration needs at least 3")
        self.names = ni
        self.lm_ind_xyz, self.lm_tpl_xyz = _landmark_points(gi, self.V, False), _landmark_points(gt, Vt, False)
        self.lm_ind_s, self.lm_tpl_s = _landmark_points(gi, self.S, True), _landmark_points(gt, St, True)
        if degree is None:
            _, meta = coefficients(tpl)
            degree = int(meta["degree"])
        self.degree = int(degree)
        self.proxy = _proxy_mesh(ind)

    def run(self, progress=None):
        V_al, T = sp.align_landmarks(self.V, self.lm_ind_xyz, self.lm_tpl_xyz, scale=True)
        rms = np.sqrt(np.mean(np.sum((_apply(T, self.lm_ind_xyz) - self.lm_tpl_xyz) ** 2, axis=1)))
        info = {"template": self.tpl.name, "method": self.method, "landmarks": len(self.names),
                "object_landmark_rms": float(rms), "matrix": np.asarray(T).ravel()}
        S_reg = self.S
        if self.method != "object":
            if self.proxy is None:
                reg = sp.register_landmarks(self.S, self.F, self.lm_ind_s, self.lm_tpl_s,
                                            method=self.method, progress=progress)
                S_reg = reg.sphere
            else:
                # The map came through a genus-0 proxy (not bijective on ind's own faces): warp
                # the proxy's certified map, its landmarks at the proxy vertices nearest them on
                # the sphere, and carry the warped map to ind's vertices as the map was.
                pV, pF, pS = self.proxy
                near = np.argmax(self.lm_ind_s @ pS.T, axis=1)
                reg = sp.register_landmarks(pS, pF, near, self.lm_tpl_s, method=self.method,
                                            progress=progress)
                info.update(proxy_landmark_offset_deg=float(np.degrees(np.arccos(np.clip(
                    np.sum(pS[near] * self.lm_ind_s, axis=1), -1, 1)).max())))
                S_reg = sp.transfer_map(self.V, self.F, pV, pF, reg.sphere)
            info.update({f"cost_{k}": v for k, v in reg.costs.items() if np.isscalar(v)})
            info.update(landmark_error_deg=float(np.degrees(reg.landmark_error)), steps=reg.steps,
                        candidates=reg.candidates)
        # The aligned individual on the registered map, at the template's degree.
        C, xinfo = sp.expand(V_al, S_reg, self.degree, self.expand_method, progress=progress,
                             return_info=True)
        return S_reg, C, info, xinfo["method"]

    def finish(self, result):
        S_reg, C, info, expand_method = result
        me = self.ind.data
        storage.save_sphere(me, S_reg, storage.SPHERE_REGISTERED)
        storage.save_coefficients(me, C, storage.COEFFS_REGISTERED, method=expand_method,
                                  sphere=storage.SPHERE_REGISTERED, template=self.tpl.name)
        me[storage.REGISTRATION] = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                    for k, v in info.items()}
        return storage.load_dict(me, storage.REGISTRATION)


class _Where:
    """Stands in for a manifest row in the cohort pipeline's messages: names the object."""

    def __init__(self, name):
        self.name = name

    def where(self, column):
        return f"{self.name} ({column})"


class LandmarkFreeJob:
    """Landmark-free registration of ind to tpl, the cohort pipeline's chain reused
    (population.pipeline.align with register="landmark-free": FOE, then SHREC and the
    correspondence refinement where this build has them) in the template's first-order-
    ellipsoid frame; the result is carried back to the template's own frame and map, so the
    registered coefficients pair with tpl's own (stored like RegisterJob's)."""

    def __init__(self, ind, tpl, degree=None, expand_method=_D["expand_method"]):
        _check_template(tpl, ind)
        self.ind, self.tpl, self.expand_method = ind, tpl, expand_method
        self.V, self.F, _ = _mesh(ind)
        self.S = _sphere(ind)
        Ct, meta = coefficients(tpl)
        self.degree = int(meta["degree"]) if degree is None else int(degree)
        if len(Ct) < (self.degree + 1) ** 2:
            raise SpharmError(f"{tpl.name} is expanded to degree {meta['degree']}, below {self.degree}: "
                              "expand it again")
        self.Vt, self.St, self.Ct = _mesh(tpl)[0], _sphere(tpl), Ct[: (self.degree + 1) ** 2]

    def run(self, progress=None):

        L = self.degree
        settings = pipeline.resolve_settings(register="landmark-free", degree=L,
                                             expand_method=self.expand_method)
        tst = dict(V=self.Vt, S=self.St, C=self.Ct, figures={}, landmarks=None)
        template = dict(coefficients=pipeline._foe(tst, L))
        C = sp.expand(self.V, self.S, L, self.expand_method, progress=progress)
        st = dict(V=self.V, S=self.S, C=C, figures={}, landmarks=None)
        Vs, Fs = pipeline.sampling_mesh(settings["level"])
        Creg = pipeline.align(st, _Where(self.ind.name), template, settings, Vs, Fs)
        # template frame: x' = R (x - c), s' = Q s; back: x = x' R + c (rows), s = s' Q
        R, Q, c = (np.asarray(tst["foe"][k]) for k in ("R", "Q", "center"))
        Creg = rotate_coefficients(Creg, Q.T) @ R
        Creg[0] += c * np.sqrt(4 * np.pi)
        info = {"template": self.tpl.name, "method": settings["landmark_free"], "landmarks": 0}
        info.update({k: v for k, v in st["figures"].items() if np.isscalar(v)})
        return st["S"] @ Q, Creg, info, self.expand_method

    finish = RegisterJob.finish


def register(ind, tpl, method=_D["register"], prefix=DEFAULT_PREFIX, degree=None, progress=None):
    """Register individual `ind` to template `tpl` by their landmark vertex groups (same names
    on both, see `landmarks`). Stores ind's registered map, registered coefficients (degree:
    the template's expansion degree unless given) and a report; returns the report dict
    (template, method, costs, landmark errors, the object-space matrix)."""
    job = RegisterJob(ind, tpl, method, prefix, degree)
    return job.finish(job.run(progress))


# --- step 6: morph --------------------------------------------------------------------

def morph(tpl, ind, degree=None, sampling=_D["sampling"], level=_D["level"], n_theta=_D["n_theta"],
          n_phi=_D["n_phi"], frame_start=1, frame_end=60, intermediate_degrees=(), name=None, collection=None,
          set_scene_range=True, prefix=DEFAULT_PREFIX, on_template=False):
    """One new object morphing tpl into ind: its Basis is the template and ind's registered
    coefficients (its plain ones if it was not registered) are blended in. Shape keys "L<d>"
    for each intermediate degree d and for `degree` (default: the lower expansion degree):
    key L<d> is the template with its degrees 0..d replaced by the individual's, so the keys,
    animated one after another from frame_start to frame_end, morph coarse shape first,
    detail last.
    on_template=False: on one sampling mesh (the template's landmark groups carried over);
    on_template=True: on a copy of the template object itself (its own vertices, faces, UVs,
    vertex groups, modifiers and materials), the Basis its own surface and key L<d> the
    template's vertices on their own map with degrees 0..d replaced, plus (1 - d / degree)
    of the template's detail above the morph degree (what its expansion misses), so the
    detail fades out over the stages and the last key is the individual itself. Returns the
    object."""
    _check_template(tpl, ind)
    Ct, mt = coefficients(tpl)
    registered = storage.COEFFS_REGISTERED in ind.data
    Ci, _ = coefficients(ind, registered)
    if on_template:
        if tpl.data.shape_keys is not None:
            raise SpharmError(f"{tpl.name} has shape keys: morph a template without them")
        S2, F2 = _sphere(tpl), None
    else:
        S2, F2 = sampling_mesh(sampling, level, n_theta, n_phi)
    m = sp.morph(Ct, Ci, S2, degree, intermediate_degrees)
    if frame_end - frame_start < len(m.degrees):
        raise SpharmError(f"frames {frame_start}..{frame_end} are too few for {len(m.degrees)} keys")
    K = (m.degrees[-1] + 1) ** 2
    name = name or f"morph_{tpl.name}_{ind.name}"
    if on_template:
        residual = _mesh(tpl)[0] - m.basis  # the template less its expansion
        L = m.degrees[-1]
        keys = [(f"L{d}", V + (1 - d / L) * residual if L else V) for d, V in zip(m.degrees, m.stages)]
        out = _template_copy(tpl, name, collection)
        _morph.add_keys(out, keys, frame_start, frame_end)
    else:
        keys = [(f"L{d}", V) for d, V in zip(m.degrees, m.stages)]
        out = _morph.build(name, m.basis, F2, keys, frame_start, frame_end, collection)
        out.matrix_world = tpl.matrix_world.copy()
    _store_result(out, S2, Ct[:K], mt, source=tpl.name)
    if not on_template:
        _transfer_landmarks(tpl, _sphere(tpl), out, S2, prefix)
    out["spharm_morph"] = {"template": tpl.name, "individual": ind.name, "registered": registered,
                           "on_template": bool(on_template),
                           "degrees": m.degrees,
                           "frames": _morph.stage_frames(frame_start, frame_end, len(m.degrees))}
    if set_scene_range:
        bpy.context.scene.frame_start, bpy.context.scene.frame_end = frame_start, frame_end
    return out
