"""Argument checks shared by the bpy-free API: numpy in, a SpharmError naming the argument out.

These checks are about what crosses the boundary (shapes, dtypes, finiteness, what fits a
C++ int); what a value means (ranges of options, degrees a sampling can carry) is checked once,
by the native core, whose std::invalid_argument arrives as the same SpharmError."""
import numpy as np

from .errors import SpharmError


def points(X, name, allow_empty=False):
    """(N, 3) finite float64 array, C-contiguous."""
    if np.iscomplexobj(X):
        raise SpharmError(f"{name} must hold real coordinates, got complex values")
    try:
        A = np.ascontiguousarray(X, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise SpharmError(f"{name} must be an (N, 3) array of numbers: {e}") from None
    if A.ndim != 2 or A.shape[1] != 3:
        raise SpharmError(f"{name} must have shape (N, 3), got {A.shape}")
    if A.shape[0] == 0 and not allow_empty:
        raise SpharmError(f"{name} is empty")
    if not np.isfinite(A).all():
        bad = int(np.flatnonzero(~np.isfinite(A).all(axis=1))[0])
        raise SpharmError(f"{name} has NaN or Inf coordinates (first at row {bad})")
    return A


def unit_vectors(S, name="S", tol=1e-6):
    """(N, 3) unit vectors; a clear error for anything else."""
    A = points(S, name)
    r = np.linalg.norm(A, axis=1)
    bad = np.flatnonzero(np.abs(r - 1) > tol)
    if bad.size:
        raise SpharmError(
            f"{name} must hold unit vectors: row {int(bad[0])} has norm {r[bad[0]]:.6g} "
            f"({bad.size} rows off); divide by np.linalg.norm({name}, axis=1, keepdims=True)")
    return A


def faces(F, n_vertices, name="F"):
    """(M, 3) int32 triangle indices into n_vertices vertices."""
    A = np.asarray(F)
    if A.ndim != 2 or A.shape[1] != 3:
        raise SpharmError(f"{name} must have shape (M, 3) (triangles), got {A.shape}")
    if A.shape[0] == 0:
        raise SpharmError(f"{name} is empty")
    if not np.issubdtype(A.dtype, np.integer):
        if not np.issubdtype(A.dtype, np.floating) or not np.all(np.isfinite(A)) or np.any(A != np.round(A)):
            raise SpharmError(f"{name} must hold integer vertex indices")
    A = A.astype(np.int64)
    lo, hi = int(A.min()), int(A.max())
    if lo < 0 or hi >= n_vertices:
        row = int(np.flatnonzero((A < 0).any(axis=1) | (A >= n_vertices).any(axis=1))[0])
        raise SpharmError(
            f"{name} row {row} indexes a vertex outside 0..{n_vertices - 1} (indices span {lo}..{hi})")
    return np.ascontiguousarray(A, dtype=np.int32)


INT32 = np.iinfo(np.int32)


def integer(v, name):
    """A Python int from an int or numpy integer (never a bool or float) that fits a C++ int."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise SpharmError(f"{name} must be an integer, got {v!r}")
    v = int(v)
    if not INT32.min <= v <= INT32.max:
        raise SpharmError(f"{name} = {v} is out of range: it must fit a 32-bit integer "
                          f"({INT32.min}..{INT32.max})")
    return v


def degree(L, name="L", maximum=2000):
    L = integer(L, name)
    if L < 0 or L > maximum:
        raise SpharmError(f"{name} must be in 0..{maximum}, got {L}")
    return L


def coefficients(C, name="C"):
    """((L+1)^2, 3) complex128 coefficients; returns (array, L)."""
    A = np.ascontiguousarray(C, dtype=np.complex128)
    if A.ndim != 2 or A.shape[1] != 3:
        raise SpharmError(f"{name} must have shape ((L+1)^2, 3), got {A.shape}")
    L = int(round(np.sqrt(A.shape[0]))) - 1
    if L < 0 or (L + 1) ** 2 != A.shape[0]:
        raise SpharmError(f"{name} must have (L+1)^2 rows, got {A.shape[0]}")
    if not np.isfinite(A).all():
        raise SpharmError(f"{name} has NaN or Inf entries")
    return A, L


def options(struct, call, given):
    """The native option struct `struct` (defaults from C++) with the keywords `given` set on it.

    A None value keeps the default. Unknown names and values of the wrong type (a float for an
    integer option, an integer beyond 32 bits, an unknown method name) raise SpharmError naming
    the option, so no option has a second default in Python."""
    o = struct()
    known = option_names(struct)
    for k, v in given.items():
        if k not in known:
            raise SpharmError(f"{call}: unknown option {k!r}: known are {', '.join(known)}")
        if v is None:
            continue
        current = getattr(o, k)
        if isinstance(current, int) and not isinstance(current, bool):
            v = integer(v, f"{call} option {k}")
        elif isinstance(current, bool):
            if not isinstance(v, (bool, np.bool_)):
                raise SpharmError(f"{call} option {k} must be True or False, got {v!r}")
            v = bool(v)
        elif isinstance(current, float):
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise SpharmError(f"{call} option {k} must be a number, got {v!r}")
            v = float(v)
        elif isinstance(current, str) and not isinstance(v, str):
            raise SpharmError(f"{call} option {k} must be a string, got {v!r}")
        try:
            setattr(o, k, v)
        except TypeError as e:  # pragma: no cover - the conversions above cover every field type
            raise SpharmError(f"{call} option {k}={v!r}: {e}") from None
    return o


def option_names(struct):
    """The option names of a native option struct, in declaration order."""
    return [k for k, v in vars(struct).items() if isinstance(v, property)]


def option_defaults(struct):
    """{name: default} of a native option struct: the C++ defaults, for docstrings."""
    o = struct()
    return {k: getattr(o, k) for k in option_names(struct)}


def document(fn, struct):
    """Fills fn's docstring fields {options} and {<option>} with the native struct's defaults,
    so the docstring shows the one copy of each default."""
    d = option_defaults(struct)
    fn.__doc__ = fn.__doc__.format(
        options=", ".join(f"{k}={v!r}" for k, v in d.items() if k != "method"), **d)
