"""One subject through the pipeline, as a pure function of its inputs and the settings.

    process_subject(subject, template, settings) -> result dict (never raises)

Steps (issue 10): load and check the mesh; parameterize unless a sphere is given; expand to
degree L; align to the template; store the registered coefficients; reconstruct them on the
common sampling mesh (icosphere of level K): the correspondence points.

Alignment (settings["register"]):
  "auto"           with landmarks on the subject and the template: the object-space
                   landmark fit, R-HSTPS (the spherical warp), then, with
                   settings["landmark_refine"] (default), the correspondence refinement
                   with the landmarks held (refine_correspondence(landmarks=)): landmarks
                   add to the shape match, they do not replace it. Else landmark-free
  "landmark-free"  always landmark-free: the steps in settings["landmark_free"], run in
                   order: "foe" (first-order ellipsoid, object and map), then
                   "shrec" (rotation of the map in coefficient space) and
                   "refine" (correspondence refinement of the map against the template)
  "none"           no alignment at all: the subject's own map, centred (a baseline)

The template's frame is its first-order-ellipsoid frame (centred, axes along x, y, z).
Errors a user can cause (bad mesh, landmarks, fold) become a failed result whose reason
names the manifest row and column; so does any other exception, with its type.
"""
import time
import traceback

import numpy as np

from ..correspondence import cached_warp_basis, refine_correspondence
from ..errors import SpharmError
from ..expansion import DEFAULT_METHOD as DEFAULT_EXPAND_METHOD, expand
from ..mesh_check import check_mesh
from ..mesh_io import load_mesh
from ..parameterization import parameterization_quality
from ..proxy import sphere_map
from ..reconstruction import reconstruct, reconstruction_error
from ..registration import DEFAULT_METHOD as DEFAULT_LANDMARK_METHOD, align_foe, align_landmarks, register_landmarks
from ..sampling import icosphere
from ..shrec import align_shrec
from .manifest import landmark_order, read_landmarks



REGISTER = ("auto", "landmark-free", "none")
LANDMARK_FREE_STEPS = ("foe", "shrec", "refine")

# Each option's default lives here (the CLI and run_cohort read it).
DEFAULTS = dict(
    degree=15,            # SPHARM-MAT's default (the add-on's too: blender/api.DEFAULTS)
    level=4,              # sampling icosphere level: 2562 correspondence points
    param_method=None,    # None: parameterize's own default
    expand_method=DEFAULT_EXPAND_METHOD,   # the core's (ExpandOptions)
    register="auto",
    landmark_method=DEFAULT_LANDMARK_METHOD,  # the core's (RegisterOptions)
    landmark_free=None,   # None: every landmark-free step (LANDMARK_FREE_STEPS)
    align_degree=15,      # degrees SHREC and the refinement compare (the stored fits keep `degree`)
    landmark_refine=True,  # the landmark chain ends with the refinement, landmarks held
    groupwise=False,      # then refine against the study's mean until it settles (groupwise.py)
)


def _align_degree(settings):
    return min(settings["align_degree"], settings["degree"])


def _shrec(C, template, st, settings):
    """SHREC (align_shrec): parameter and object rotation in coefficient space, compared
    on degrees 1..align_degree (a rotation is fixed by the coarse shape); C keeps its degree."""
    res = align_shrec(C, template["coefficients"], degree=_align_degree(settings))
    Rp, Ro = np.asarray(res.param_rotation), np.asarray(res.object_rotation)
    st["S"] = st["S"] @ Rp.T                       # X_al(s) = scale Ro X(Rp^T s) + t
    st["V"] = res.scale * st["V"] @ Ro.T + res.translation
    st["figures"].update(shrec_distance=res.distance, shrec_initial=res.initial_distance,
                         shrec_ambiguous=float(res.ambiguous))
    return np.asarray(res.coeffs)


def _dense_level(L):
    """The icosphere level with at least 2 (L+1)^2 points (a well-posed re-expansion)."""
    k = 0
    while 10 * 4 ** k + 2 < 2 * (L + 1) ** 2:
        k += 1
    return k


def refine(C, target, settings, Vs, Fs, landmarks=None, **options):
    """refine_correspondence of the aligned coefficients C against the target
    coefficients (the template's, or a group-wise mean), compared to degree align_degree,
    landmarks (p, q) held when given. Returns (registered coefficients, figures): the
    subject on the warped map, re-expanded at its full degree L from a sampling dense
    enough for L. options: more refine_correspondence options (warp_degree ...)."""
    L = settings["degree"]
    n = (_align_degree(settings) + 1) ** 2
    res = refine_correspondence(C[:n], target[:n], (Vs, Fs), landmarks=landmarks, **options)
    Ro, t = np.asarray(res.object_rotation), np.asarray(res.translation)
    Sd, _ = icosphere(_dense_level(L))
    B, _ = cached_warp_basis(_warp_degree(len(res.warp)), Sd)
    Z = Sd + B @ res.warp
    Wd = Z / np.linalg.norm(Z, axis=1, keepdims=True)
    Creg = expand(reconstruct(C, Wd) @ Ro.T + t, Sd, L)
    figs = dict(refine_rms_before=res.rms_before, refine_rms_after=res.rms_after,
                refine_iterations=res.iterations, refine_converged=float(res.converged))
    if landmarks is not None:
        figs["landmark_residual"] = res.landmark_residual
    return Creg, figs


def _refine(C, template, st, Vs, Fs, settings):
    """refine against the template; keeps the aligned coefficients and the landmarks held
    (st) for a group-wise pass (groupwise.py)."""
    st["C_aligned"] = C
    Creg, figs = refine(C, template["coefficients"], settings, Vs, Fs, st.get("held"))
    st["figures"].update(figs)
    return Creg


def _warp_degree(K):
    """The warp degree d of a tangent-field coefficient vector of length K = 2 ((d+1)^2 - 1)."""
    return int(round(np.sqrt(K / 2 + 1))) - 1


def landmark_free_steps():
    """The landmark-free steps, in order (the default chain)."""
    return LANDMARK_FREE_STEPS


def resolve_settings(**settings):
    """The full settings dict: DEFAULTS updated by settings, with the landmark-free chain
    spelled out (so a study records exactly the steps it ran). Raises SpharmError for an
    unknown name or value."""
    unknown = set(settings) - set(DEFAULTS) - {"template"}
    if unknown:
        raise SpharmError(f"unknown cohort setting(s) {', '.join(sorted(unknown))}: "
                          f"choose from {', '.join(sorted(DEFAULTS))}, template")
    s = dict(DEFAULTS, template=None)
    s.update({k: v for k, v in settings.items() if v is not None})
    if s["register"] not in REGISTER:
        raise SpharmError(f"unknown register {s['register']!r}: choose one of {', '.join(REGISTER)}")
    for k in ("degree", "level", "align_degree"):
        if isinstance(s[k], bool) or not isinstance(s[k], (int, np.integer)) or s[k] < (0 if k == "level" else 1):
            raise SpharmError(f"{k} must be a positive integer, got {s[k]!r}")
        s[k] = int(s[k])
    for k in ("landmark_refine", "groupwise"):
        if not isinstance(s[k], (bool, np.bool_)):
            raise SpharmError(f"{k} must be True or False, got {s[k]!r}")
        s[k] = bool(s[k])
    have = landmark_free_steps()
    lf = s["landmark_free"] or have
    lf = tuple(lf.split("+")) if isinstance(lf, str) else tuple(lf)
    bad = [x for x in lf if x not in have]
    if bad or not lf or lf[0] != "foe":
        raise SpharmError(f"landmark_free must start with foe and use only {'+'.join(have)}, "
                          f"got {'+'.join(lf)}")
    s["landmark_free"] = "+".join(lf)
    return s


def sampling_mesh(level):
    """The common sampling mesh (Vs, Fs): the icosphere of the given level."""
    return icosphere(level)


class _Fail(Exception):
    def __init__(self, where, error):
        super().__init__(f"{where}: {error}")


def _step(where, fn, *args, **kw):
    try:
        return fn(*args, **kw)
    except (SpharmError, MemoryError) as e:
        raise _Fail(where, f"{type(e).__name__}: {e}") from e


def _prepare(subject, settings, degree):
    """Load, check, map and expand one mesh. Returns a state dict."""
    t0 = time.perf_counter()
    V, F = _step(subject.where("mesh"), load_mesh, subject.mesh)
    if subject.proxy == "never":  # else sphere_map decides (manifest column proxy)
        _step(subject.where("mesh"), check_mesh, V, F)
    if subject.sphere:
        S, _ = _step(subject.where("sphere"), load_mesh, subject.sphere)
        if S.shape != V.shape:
            raise _Fail(subject.where("sphere"), f"{len(S)} vertices but the mesh has {len(V)}")
        S = S - S.mean(axis=0)
        S = S / np.linalg.norm(S, axis=1, keepdims=True)
    else:
        kw = {"method": settings["param_method"]} if settings["param_method"] else {}
        S, _ = _step(subject.where("mesh") + " (parameterize)", sphere_map, V, F, subject.proxy, **kw)
    q = parameterization_quality(V, F, S)
    t1 = time.perf_counter()
    C = _step(subject.where("mesh") + " (expand)", expand, V, S, degree, settings["expand_method"])
    figs = {"vertices": len(V), "map_flipped": q["flipped"], "map_adc_avg": q["adc_avg"],
            "map_adc_worst": q["adc_worst"], "map_ldc_avg": q["ldc_avg"],
            "map_ldc_worst": q["ldc_worst"], "map_bijective": float(q["bijective"]),
            "seconds_map": t1 - t0, "seconds_expand": time.perf_counter() - t1}
    lm = None
    if subject.landmarks:
        lm = _step(subject.where("landmarks"), read_landmarks, subject.landmarks)
        bad = {k: v for k, v in lm.items() if not 0 <= v < len(V)}
        if bad:
            raise _Fail(subject.where("landmarks"), f"vertex indices {bad} outside 0..{len(V) - 1}")
    return dict(V=V, F=F, S=S, C=C, landmarks=lm, figures=figs)


def _foe(st, degree):
    C, info = align_foe(st["V"], st["S"], degree, return_info=True, coefficients=st["C"])
    st.update(V=info["vertices"], S=info["sphere"], foe=info)
    return C


def prepare_template(subject, settings, Vs):
    """The template: its mesh normalised by the first-order ellipsoid (its frame is the
    study's), its coefficients, points on the sampling mesh Vs and landmarks (names, sphere
    positions on its normalised map, positions in its frame). Raises SpharmError."""
    try:
        st = _prepare(subject, settings, settings["degree"])
        C = _step(subject.where("mesh") + " (template FOE)", _foe, st, settings["degree"])
    except _Fail as e:
        raise SpharmError(f"the template cannot be used: {e}") from None
    foe = st["foe"]
    out = dict(coefficients=C, points=reconstruct(C, Vs), source=subject.id,
               figures=st["figures"], landmark_names=None,
               frame_rotation=np.asarray(foe["R"]).tolist(), frame_center=np.asarray(foe["center"]).tolist())
    if st["landmarks"]:
        names = landmark_order(st["landmarks"])
        idx = np.array([st["landmarks"][n] for n in names])
        out.update(landmark_names=names, landmarks_sphere=st["S"][idx], landmarks_xyz=st["V"][idx])
    return out


def _landmark_fit(st, subject, template, settings):
    names = template["landmark_names"]
    if sorted(st["landmarks"]) != names:
        raise _Fail(subject.where("landmarks"),
                    f"landmark names {landmark_order(st['landmarks'])} differ from the template's {names}")
    idx = np.array([st["landmarks"][n] for n in names])
    V1, T = _step(subject.where("landmarks") + " (object fit)", align_landmarks,
                  st["V"], st["V"][idx], template["landmarks_xyz"], scale=False)
    reg = _step(subject.where("landmarks") + " (" + settings["landmark_method"] + ")",
                register_landmarks, st["S"], st["F"], idx, template["landmarks_sphere"],
                method=settings["landmark_method"])
    st.update(V=V1, S=reg.sphere, held=(np.asarray(template["landmarks_sphere"], float), reg.sphere[idx]))
    st["figures"].update({f"reg_{k}": v for k, v in reg.costs.items()})
    st["figures"]["reg_landmark_error"] = reg.landmark_error
    return expand(V1, reg.sphere, settings["degree"], settings["expand_method"])


def _rms(C, Ct):
    """Coefficient-space distance: RMS over the sphere of the surface difference (Parseval)."""
    n = min(len(C), len(Ct))
    return float(np.sqrt(np.sum(np.abs(C[1:n] - Ct[1:n]) ** 2) / (4 * np.pi)))


def align(st, subject, template, settings, Vs, Fs):
    """Registered coefficients of the prepared subject st in the template's frame; updates
    st (V, S in that frame, method and cost figures). Vs, Fs: the sampling mesh."""
    L = settings["degree"]
    how = settings["register"]
    if how == "none":
        st["figures"]["method"] = "none"
        c = st["V"].mean(axis=0)
        st["V"] = st["V"] - c
        C = st["C"].copy()
        C[0] -= c * np.sqrt(4 * np.pi)
        return C
    if how == "auto" and st["landmarks"] and template.get("landmark_names"):
        C = _landmark_fit(st, subject, template, settings)
        st["figures"]["method"] = settings["landmark_method"]
        if settings["landmark_refine"]:
            st["figures"]["method"] += "+refine"
            C = _step(subject.where("landmarks") + " (refine)", _refine, C, template, st, Vs, Fs, settings)
        return C
    steps = settings["landmark_free"].split("+")
    st["figures"]["method"] = settings["landmark_free"]
    C = _step(subject.where("mesh") + " (foe)", _foe, st, L)
    st["figures"]["rms_foe"] = _rms(C, template["coefficients"])
    if "shrec" in steps:
        C = _step(subject.where("mesh") + " (shrec)", _shrec, C, template, st, settings)
        st["figures"]["rms_shrec"] = _rms(C, template["coefficients"])
    if "refine" in steps:
        C = _step(subject.where("mesh") + " (refine)", _refine, C, template, st, Vs, Fs, settings)
    return C


def process_subject(subject, template, settings, Vs, Fs):
    """Run one subject (a manifest.Subject) against the prepared template (prepare_template)
    with the resolved settings; Vs, Fs: the sampling mesh.

    Returns {"status": "done", "coefficients", "registered", "points", "figures"} (and, when
    the chain ended with the refinement, "aligned": the coefficients before it, and
    "held": the landmarks it held, for groupwise.py) or
    {"status": "failed: <manifest row, column: reason>", "figures"}. Never raises.
    """
    t0 = time.perf_counter()
    try:
        st = _prepare(subject, settings, settings["degree"])
        Creg = align(st, subject, template, settings, Vs, Fs)
        points = reconstruct(Creg, Vs)
        # E_m, E_a: the expansion's fit to the mesh on its aligned map (before a refinement
        # warp, whose inverse is not computed)
        Em, Ea = reconstruction_error(st["V"], reconstruct(st.get("C_aligned", Creg), st["S"]))
        st["figures"].update(E_m=Em, E_a=Ea, rms_template=_rms(Creg, template["coefficients"]),
                             seconds=time.perf_counter() - t0)
        out = dict(status="done", coefficients=st["C"], registered=Creg, points=points,
                   figures=st["figures"])
        if "C_aligned" in st:
            out["aligned"] = st["C_aligned"]
            if st.get("held") is not None:
                out["held"] = np.stack(st["held"])
        return out
    except _Fail as e:
        reason = str(e)
    except MemoryError:
        reason = f"{subject.where('mesh')}: out of memory"
    except Exception as e:  # a bug or an unforeseen input: this subject alone fails
        tb = traceback.extract_tb(e.__traceback__)[-1]
        reason = (f"manifest row {subject.row} (id {subject.id!r}): {type(e).__name__}: {e} "
                  f"(at {tb.name}, line {tb.lineno})")
    return dict(status="failed: " + reason.replace("\n", " "),
                figures={"seconds": time.perf_counter() - t0})
