"""Where spharm-tools keeps its results on a Blender object (all of it survives saving).

Everything lives on the object's mesh data (``obj.data``), so it travels with the mesh:

- point attribute ``spharm_sphere`` (FLOAT_VECTOR, POINT): the spherical parameterization,
  one unit vector per vertex (float32, as all Blender attributes);
- point attribute ``spharm_sphere_registered``: the map after landmark registration;
- custom property ``spharm_coeffs`` (and ``spharm_coeffs_registered`` for the registered map):
  a group with ``degree`` (int L), ``re_im`` (float64 array of length (L+1)^2 * 3 * 2: the
  ((L+1)^2, 3) complex coefficients, row l*l+l+m, as interleaved real/imaginary parts in
  C order), ``n_vertices`` (vertex count they were computed for), ``method`` and ``sphere``
  (the attribute they were fitted on);
- custom properties ``spharm_quality`` (parameterization quality figures),
  ``spharm_registration`` (template, method, distortion costs, landmark error) and
  ``spharm_check`` (``ok`` or the defect message of the last mesh check).
"""
import numpy as np

from . import mesh_io

SPHERE = "spharm_sphere"
SPHERE_REGISTERED = "spharm_sphere_registered"
COEFFS = "spharm_coeffs"
COEFFS_REGISTERED = "spharm_coeffs_registered"
QUALITY = "spharm_quality"
REGISTRATION = "spharm_registration"
CHECK = "spharm_check"
PROXY = "spharm_proxy"  # the genus-0 proxy's report, when the map came through one
PROXY_MESH = "spharm_proxy_mesh"  # that proxy's V, F and sphere map (flat), for registration


def save_coefficients(mesh, C, key=COEFFS, **meta):
    """Store complex coefficients C ((L+1)^2, 3) under mesh[key] with extra string/number meta."""
    C = np.ascontiguousarray(C, dtype=np.complex128)
    L = int(round(np.sqrt(C.shape[0]))) - 1
    group = {"degree": L, "re_im": C.view(np.float64).ravel(), "n_vertices": len(mesh.vertices)}
    group.update(meta)
    mesh[key] = group


def load_coefficients(mesh, key=COEFFS):
    """(C, meta dict) stored under mesh[key], or (None, {}) when there are none."""
    group = mesh.get(key)
    if group is None:
        return None, {}
    meta = {k: group[k] for k in group.keys() if k != "re_im"}
    flat = np.array(group["re_im"], dtype=np.float64)
    C = flat.view(np.complex128).reshape(-1, 3)
    return C, meta


def save_sphere(mesh, S, name=SPHERE):
    mesh_io.set_point_attribute(mesh, name, S)


def load_sphere(mesh, name=SPHERE):
    """Unit sphere positions (N, 3) of attribute `name`, renormalised (float32 storage), or
    None when absent or not a map (zero rows, e.g. after vertices were added in Edit Mode)."""
    S = mesh_io.get_point_attribute(mesh, name)
    if S is None:
        return None
    r = np.linalg.norm(S, axis=1, keepdims=True)
    if np.any(np.abs(r - 1) > 1e-3):
        return None
    return S / r


def save_dict(mesh, key, values):
    """Store a flat dict of numbers/strings as a custom property group (None dropped)."""
    mesh[key] = {k: (float(v) if isinstance(v, (np.floating, np.integer)) else v)
                 for k, v in values.items() if v is not None}


def load_dict(mesh, key):
    group = mesh.get(key)
    return {} if group is None else group.to_dict()


_PROPS = (COEFFS, COEFFS_REGISTERED, QUALITY, REGISTRATION, CHECK, PROXY, PROXY_MESH)
_ATTRS = (SPHERE, SPHERE_REGISTERED)


def snapshot(mesh):
    """What spharm-tools stored on `mesh` (maps, coefficients, reports), for `restore`."""
    props = {k: (mesh[k].to_dict() if hasattr(mesh[k], "to_dict") else mesh[k]) for k in _PROPS if k in mesh}
    attrs = {k: mesh_io.get_point_attribute(mesh, k) for k in _ATTRS if k in mesh.attributes}
    return props, attrs


def restore(mesh, snap):
    """Put back a `snapshot`: a step chain that failed half-way leaves the mesh as it was."""
    props, attrs = snap
    for k in _PROPS:
        if k in props:
            mesh[k] = props[k]
        elif k in mesh:
            del mesh[k]
    for k in _ATTRS:
        if k in attrs:
            mesh_io.set_point_attribute(mesh, k, attrs[k])
        elif k in mesh.attributes:
            mesh.attributes.remove(mesh.attributes[k])
