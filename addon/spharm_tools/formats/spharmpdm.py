"""SPHARM-PDM .coef coefficient files (text).

Layout: `{ K,{x, y, z},{x, y, z},...}` with K = (L+1)^2 triples (SPHARM-PDM prints 6
decimals; any C float is accepted here, and this writer prints 17 significant digits).

Basis (SPHARM-PDM's SphericalHarmonicPolynomial / ParametricMeshToSPHARMSpatialObjectFilter):
real, x(theta, phi) = sum_l [ a_l0 N_l0 P_l0(cos theta)
                             + sum_{m=1..l} (a_lm^cos cos(m phi) + a_lm^sin sin(m phi)) N_lm P_lm ]
with N_lm = sqrt((2l+1)/(4 pi) (l-m)!/(l+m)!), P_lm including the Condon-Shortley phase, and no
sqrt(2) on the m > 0 terms. Order of the K triples within degree l:
a_l0, a_l1^cos, a_l1^sin, a_l2^cos, a_l2^sin, ..., a_ll^cos, a_ll^sin (row l*l + 2m - 1 for cos,
l*l + 2m for sin). The coefficients are fitted on the _para map with theta = acos(z),
phi = atan2(y, x): the same angles as ours, so for that map
    c_l0 = a_l0,  c_lm = (a_lm^cos - i a_lm^sin) / 2,  c_l,-m = (-1)^m conj(c_lm)   (m > 0),
and back a_lm^cos = 2 Re c_lm, a_lm^sin = -2 Im c_lm.

SPHARM-PDM's own SPHARM surfaces (*SPHARM*.meta/.vtk, from SphericalHarmonicMeshSource) are
evaluated at phi' = atan2(y, x) + pi, theta' = atan(z / rho) + pi/2 of its subdivided
icosahedron's point u, i.e. at the standard angles of -u: vertex i of such a surface is
reconstruct(C, -u_i), not reconstruct(C, u_i).
"""
import re

import numpy as np

from ..errors import SpharmError

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf)"
_HEAD = re.compile(r"\s*\{\s*(\d+)\s*,")
_TRIPLE = re.compile(r"\s*\{\s*(" + _NUM + r")\s*,\s*(" + _NUM + r")\s*,\s*(" + _NUM + r")\s*\}\s*,?",
                     re.IGNORECASE)


def _layout(L):
    """l and m >= 0 of each cos row, its sin row (-1 for m = 0), for SPHARM-PDM's order."""
    rows = [(l, m, l * l + 2 * m - 1 if m else l * l, l * l + 2 * m if m else -1)
            for l in range(L + 1) for m in range(l + 1)]
    return np.array(rows, dtype=np.int64).T


def from_pdm(A):
    """SPHARM-PDM real coefficients ((L+1)^2, 3) -> our complex C (see the module docstring)."""
    A = np.asarray(A, dtype=np.float64)
    L = int(round(np.sqrt(len(A)))) - 1
    l, m, rc, rs = _layout(L)
    C = np.zeros((len(A), 3), np.complex128)
    z = m == 0
    C[l[z] * l[z] + l[z]] = A[rc[z]]
    p = ~z
    c = (A[rc[p]] - 1j * A[rs[p]]) / 2
    C[l[p] * l[p] + l[p] + m[p]] = c
    C[l[p] * l[p] + l[p] - m[p]] = ((-1.0) ** m[p])[:, None] * np.conj(c)
    return C


def to_pdm(C, tol=1e-9):
    """Our C -> SPHARM-PDM real coefficients. SpharmError if C is not the expansion of a real
    surface (c_l,-m = (-1)^m conj(c_lm) to tol relative), which the real basis cannot hold."""
    C = np.asarray(C, dtype=np.complex128)
    L = int(round(np.sqrt(len(C)))) - 1
    l, m, rc, rs = _layout(L)
    pos, neg = l * l + l + m, l * l + l - m
    mirror = ((-1.0) ** m)[:, None] * np.conj(C[neg])
    scale = max(np.abs(C).max(), np.finfo(float).tiny)
    bad = np.abs(C[pos] - mirror).max(axis=1) > tol * scale
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise SpharmError(f"C is not the expansion of a real surface (row {pos[i]}: "
                          f"c_{l[i]},{m[i]} != (-1)^m conj(c_{l[i]},{-m[i]})); SPHARM-PDM's "
                          f"real basis cannot store it")
    A = np.zeros((len(C), 3))
    c = (C[pos] + mirror) / 2
    z = m == 0
    A[rc[z]] = c[z].real
    A[rc[~z]] = 2 * c[~z].real
    A[rs[~z]] = -2 * c[~z].imag
    return A


def parse(text, path):
    """The (K, 3) real coefficient rows of a .coef file's text."""
    h = _HEAD.match(text)
    if not h:
        raise SpharmError(f"{path} is not a SPHARM-PDM .coef file: it must start with "
                          f"'{{ K,' (the number of coefficient triples)")
    K = int(h.group(1))
    L = int(round(np.sqrt(K))) - 1
    if K == 0 or (L + 1) ** 2 != K:
        raise SpharmError(f"{path}: the header says {K} coefficient triples, not a square "
                          f"(L+1)^2")
    rows, pos = [], h.end()
    for _ in range(K):
        t = _TRIPLE.match(text, pos)
        if not t:
            near = text[pos:pos + 30].strip()
            raise SpharmError(f"{path} is truncated or malformed at coefficient {len(rows)} of "
                              f"{K}: expected '{{x, y, z}}', found {near!r}")
        rows.append(t.groups())
        pos = t.end()
    if text[pos:].strip() != "}":
        raise SpharmError(f"{path}: expected the closing '}}' after {K} coefficients, found "
                          f"{text[pos:pos + 30].strip()!r}")
    A = np.array(rows, dtype=np.float64)
    if not np.isfinite(A).all():
        raise SpharmError(f"{path} has NaN or Inf coefficients")
    return A


def read_coefficients(path):
    try:
        text = path.read_text(encoding="ascii")
    except UnicodeDecodeError:
        raise SpharmError(f"{path} is not a text .coef file (non-ASCII bytes)") from None
    A = parse(text, path)
    L = int(round(np.sqrt(len(A)))) - 1
    return from_pdm(A), {"format": "spharm-pdm", "degree": L, "path": str(path)}


def format_coef(A):
    rows = ",\n".join("{" + ", ".join(f"{x:.17g}" for x in r) + "}" for r in A)
    return f"{{ {len(A)},{rows}}}\n"


def write_coefficients(path, C, **extra):
    if extra:
        raise SpharmError(f".coef files store coefficients only, not {', '.join(extra)}")
    text = format_coef(to_pdm(C))
    path.write_text(text, encoding="ascii")
