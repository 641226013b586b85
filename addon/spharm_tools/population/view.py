"""What a population looks like, without Blender: mode shapes at k sigma, the mode sweep,
per-point statistics as scalar fields with their colour ramps, and the legend image.

The Blender view (spharm_tools.blender.population) only moves these arrays into objects,
shape keys, attributes and a material; the same ramp colours the viewport's colour
attribute, the material's ColorRamp node (viewport and Cycles) and the legend, so the three
agree.

Colours: ramp stops are given in display sRGB (what a legend shows); Blender's colour
attributes and ramp nodes take scene-linear values, see `srgb_to_linear`. The renders use
Blender's "Standard" view transform, under which linear values display as these sRGB ones.
"""
import math
from dataclasses import dataclass

import numpy as np

from ..errors import SpharmError
from .inference import ALPHA  # noqa: F401 (view.ALPHA: the level the maps mark)

SIGMA_KEY = 3.0          # a mode's shape key holds the mean + 3 sigma along the mode
SIGMA_RANGE = 3.0        # its "Mode k (sigma)" property spans -3..+3

# Sequential ramp (the anchors of matplotlib's viridis), sRGB.
VIRIDIS = ((0.0, (0.267, 0.005, 0.329)), (0.25, (0.231, 0.322, 0.545)),
           (0.5, (0.129, 0.569, 0.549)), (0.75, (0.369, 0.788, 0.384)),
           (1.0, (0.992, 0.906, 0.145)))
# Diverging ramp for signed statistics (blue - white - red), sRGB.
DIVERGING = ((0.0, (0.129, 0.400, 0.675)), (0.5, (0.969, 0.969, 0.969)),
             (1.0, (0.698, 0.094, 0.169)))
NOT_SIGNIFICANT = (0.62, 0.62, 0.62)
HOT = ((0.0, (0.75, 0.05, 0.05)), (0.5, (1.0, 0.55, 0.0)), (1.0, (1.0, 0.95, 0.35)))


def mode_name(k):
    """Name of mode k's shape key (k = 1, 2, ...)."""
    return f"Mode {k}"


def mode_property(k):
    """Name of the custom property (in sigma) that drives mode k's shape key."""
    return f"Mode {k} (sigma)"


def mode_shape(pca, index, sigma):
    """Points (P, 3) of pca.mean + sigma * sqrt(variance[index]) * modes[index]; index 0 is
    mode 1. pca: an object with .mean (P, 3), .modes (k, P, 3) unit norm, .variance (k,)."""
    if not 0 <= index < len(pca.variance):
        raise SpharmError(f"mode {index + 1} does not exist: the PCA has {len(pca.variance)} modes")
    return np.asarray(pca.mean) + sigma * math.sqrt(max(float(pca.variance[index]), 0.0)) * np.asarray(pca.modes[index])


def sweep_keyframes(frame_start, frame_end, sigma=SIGMA_RANGE):
    """[(frame, sigma value)] of one sweep along a mode: 0, +sigma, -sigma, 0 at frame_start,
    the first quarter, the third quarter and frame_end (integer frames, strictly increasing)."""
    if frame_end - frame_start < 4:
        raise SpharmError(f"a mode sweep needs at least 4 frames, got {frame_start}..{frame_end}")
    f = [int(round(x)) for x in np.linspace(frame_start, frame_end, 5)]
    return [(f[0], 0.0), (f[1], sigma), (f[3], -sigma), (f[4], 0.0)]


# ----------------------------------------------------------------------------- colours
def srgb_to_linear(c):
    """Scene-linear values of display sRGB values in [0, 1] (the sRGB transfer function)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


@dataclass(frozen=True)
class Field:
    """A per-point scalar to show: values (P,), shown on [vmin, vmax] through the ramp
    `stops` ((position in [0, 1], sRGB triple), increasing positions). threshold: a value
    marked on the legend (the significance level, for p-value maps), or None."""
    name: str
    label: str
    values: np.ndarray
    vmin: float
    vmax: float
    stops: tuple
    threshold: float = None

    def unit(self, values=None):
        """Values mapped to [0, 1] by the field's range (clamped)."""
        v = self.values if values is None else np.asarray(values, dtype=np.float64)
        return np.nan_to_num(np.clip((v - self.vmin) / (self.vmax - self.vmin), 0.0, 1.0))

    def rgba(self, values=None, linear=True):
        """(P, 4) colours of the values (scene-linear unless linear=False), alpha 1."""
        return ramp_rgba(self.unit(values), self.stops, linear)


def ramp_rgba(t, stops, linear=True):
    """(N, 4) RGBA of positions t in [0, 1] on a piecewise-linear ramp of sRGB stops,
    interpolated in display sRGB as the legend shows it; scene-linear unless linear=False."""
    t = np.asarray(t, dtype=np.float64).ravel()
    pos = np.array([s[0] for s in stops])
    col = np.array([s[1] for s in stops], dtype=np.float64)
    rgb = np.stack([np.interp(t, pos, col[:, j]) for j in range(3)], axis=1)
    if linear:
        rgb = srgb_to_linear(rgb)
    return np.hstack([rgb, np.ones((len(t), 1))])


def significance_stops(vmax, alpha=ALPHA):
    """Ramp of a -log10 p map on [0, vmax]: grey below -log10(alpha) (not significant),
    red to yellow above it."""
    t = -math.log10(alpha) / vmax
    if not 0 < t < 1:
        raise SpharmError(f"the -log10 p range must exceed -log10({alpha}), got {vmax}")
    eps = min(1e-3, t / 2)
    return ((0.0, NOT_SIGNIFICANT), (t - eps, NOT_SIGNIFICANT),
            *((t + s * (1 - t), c) for s, c in HOT))


def neglog10(p):
    """-log10 of p-values (p > 0 always for permutation p-values; clipped at 1e-300)."""
    return -np.log10(np.clip(np.asarray(p, dtype=np.float64), 1e-300, 1.0))


def statistic_fields(test, alpha=ALPHA):
    """The fields of a group test result (.statistic, .p_fwe, .p_fdr, .effect, and .test
    "hotelling" or "normal_t"), keyed by name:
      p_fwe   -log10 of the family-wise p-value (significant: above -log10 alpha)
      p_fdr   -log10 of the Benjamini-Hochberg p-value
      statistic   Hotelling T^2 (0..max), or the signed t along the normal (symmetric range)
      effect  |mean difference a - b| per point (0..max), or |displacement per unit| of
              a numeric regressor
      effect_size  the standardised effect (when the result has one; signed for the
              normal t)
    The p maps share one range, [0, max(their largest value, 2 * -log10 alpha)], so the
    threshold sits at most halfway up the ramp."""
    fwe, fdr = neglog10(test.p_fwe), neglog10(test.p_fdr)
    top = max(float(fwe.max()), float(fdr.max()), 2 * -math.log10(alpha))
    sig = significance_stops(top, alpha)
    stat = np.asarray(test.statistic, dtype=np.float64)
    if getattr(test, "test", "hotelling") == "normal_t":
        m = _top(np.abs(stat))
        statistic = Field("statistic", "t along the normal", stat, -m, m, DIVERGING)
    else:
        statistic = Field("statistic", "Hotelling T\u00b2", stat, 0.0, _top(stat), VIRIDIS)
    mag = np.linalg.norm(np.asarray(test.effect, dtype=np.float64), axis=-1)
    regressor = getattr(test, "regressor", None)
    label = f"|displacement per unit of {regressor}|" if regressor else "|mean difference a - b|"
    fwe_label = "-log10 p (family-wise, TFCE)" if getattr(test, "tfce", None) is not None \
        else "-log10 p (family-wise)"
    fields = {
        "p_fwe": Field("p_fwe", fwe_label, fwe, 0.0, top, sig, -math.log10(alpha)),
        "p_fdr": Field("p_fdr", "-log10 p (FDR)", fdr, 0.0, top, sig, -math.log10(alpha)),
        "statistic": statistic,
        "effect": Field("effect", label, mag, 0.0, _top(mag), VIRIDIS),
    }
    size = getattr(test, "effect_size", None)
    if size is not None:
        size = np.asarray(size, dtype=np.float64)
        if getattr(test, "test", "hotelling") == "normal_t":
            m = _top(np.abs(size))
            fields["effect_size"] = Field("effect_size", "standardised effect", size, -m, m, DIVERGING)
        else:
            fields["effect_size"] = Field("effect_size", "standardised effect", size, 0.0,
                                          _top(size), VIRIDIS)
    return fields


def _top(values):
    """The top of a field's range: its largest finite value (a statistic is infinite where
    the residuals are degenerate; it is then shown at the top of the ramp), at least 1e-12."""
    finite = values[np.isfinite(values)]
    return max(float(finite.max()) if finite.size else 0.0, 1e-12)


def write_legend(field, path, title=None, size=(6.0, 1.3), dpi=100):
    """A colour bar of `field` (its ramp on [vmin, vmax], the threshold marked) as a PNG at
    `path`, drawn with matplotlib's Agg backend. Returns the path."""
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg
    except ImportError:
        raise SpharmError("legend images need matplotlib: pip install matplotlib "
                          "(Debian's Blender: apt install python3-matplotlib)") from None
    t = np.linspace(0.0, 1.0, 512)
    bar = ramp_rgba(t, field.stops, linear=False)[None, :, :3]
    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0.05, 0.45, 0.9, 0.3])
    ax.imshow(bar, aspect="auto", extent=(field.vmin, field.vmax, 0, 1))
    ax.set_yticks([])
    if field.threshold is not None:
        ax.axvline(field.threshold, color="black", linewidth=1.5)
        ax.text(field.threshold, 1.08, f"p = {10 ** -field.threshold:.3g}", ha="center",
                va="bottom", fontsize=8, transform=ax.get_xaxis_transform())
    ax.set_xlabel(title or field.label, fontsize=9)
    ax.tick_params(labelsize=8)
    fig.savefig(str(path))
    return path


# ----------------------------------------------------------------------------- analyses
TRAJECTORY_PERCENTILES = (10, 30, 50, 70, 90)   # the shape keys of a regression
RENDER_PERCENTILES = (10, 50, 90)                # the report's renders of it
DIRECTION_SIGMA = 3.0                            # a discriminant key: mean + 3 SD along it


def trajectory_values(values, percentiles=TRAJECTORY_PERCENTILES):
    """The values of a regressor at its percentiles (finite values only), increasing and
    distinct."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size < 2 or v.min() == v.max():
        raise SpharmError("a trajectory needs a regressor with at least two distinct values")
    return np.unique(np.percentile(v, percentiles))


def trajectory_key(label, value):
    """Name of the shape key holding the fitted shape at `value` of the regressor."""
    return f"{label} = {value:.4g}"


def trajectory_expressions(at, var="v"):
    """Driver expressions (Blender simple expressions of the slider `var`) for the keys of
    the fitted shapes at the increasing values `at`: piecewise-linear hat weights that sum
    to 1 on [at[0], at[-1]], so the mix is the linear interpolation of the fitted shapes,
    which for a linear model is the fitted shape at the slider's value itself."""
    at = [float(a) for a in at]
    if len(at) == 1:
        return ["1"]
    out = []
    for k, a in enumerate(at):
        parts = []
        if k > 0:
            parts.append(f"({var} - {at[k - 1]!r}) / {a - at[k - 1]!r}")
        if k < len(at) - 1:
            parts.append(f"({at[k + 1]!r} - {var}) / {at[k + 1] - a!r}")
        inner = parts[0] if len(parts) == 1 else f"min({parts[0]}, {parts[1]})"
        out.append(f"max(0.0, min(1.0, {inner}))")
    return out


def hat_weights(at, v):
    """The weights the expressions of `trajectory_expressions` give at slider value v."""
    at = np.asarray(at, dtype=np.float64)
    return np.interp(v, at, np.eye(len(at))[0]) if len(at) == 1 else \
        np.array([np.interp(v, at, row) for row in np.eye(len(at))])


def sweep_values(lo, hi, frame_start, frame_end):
    """[(frame, value)] of a regressor's sweep: lo, hi, lo at the start, middle and end."""
    if frame_end - frame_start < 2:
        raise SpharmError(f"a sweep needs at least 2 frames, got {frame_start}..{frame_end}")
    mid = int(round((frame_start + frame_end) / 2))
    return [(int(frame_start), float(lo)), (mid, float(hi)), (int(frame_end), float(lo))]
