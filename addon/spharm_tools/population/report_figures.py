"""The report's figures, drawn by matplotlib (an optional dependency: reports only). Each
function draws one figure into `path` with the pyplot module `plt` (pyplot() gives it)."""
import numpy as np


def pyplot():
    """matplotlib's pyplot on the Agg backend (set before pyplot is first imported)."""
    import matplotlib  # optional (reports only)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path, plt, dpi=120, tight=True):
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def scree(pca, path, plt):
    """Variance explained per mode (bars) and cumulated (line)."""
    fig, ax = plt.subplots(figsize=(5, 3.4))
    k = np.arange(1, len(pca.explained) + 1)
    ax.bar(k, 100 * pca.explained, color="#4477aa", label="mode")
    ax.plot(k, 100 * np.cumsum(pca.explained), "o-", color="#cc6677", ms=3,
            label="cumulative")
    ax.set_xlabel("mode")
    ax.set_ylabel("variance explained (%)")
    ax.set_ylim(0, 100)
    ax.legend(frameon=False)
    _save(fig, path, plt)


def scores(pca, labels, present, path, plt):
    """The subjects' scores of modes 1 and 2 (in sigma), coloured by their label."""
    fig, ax = plt.subplots(figsize=(4.6, 4))
    if pca.scores.shape[1] < 2:
        ax.text(0.5, 0.5, "fewer than two modes", ha="center", transform=ax.transAxes)
    else:
        colours = plt.get_cmap("tab10")
        for j, value in enumerate(present):
            sel = labels == value
            ax.scatter(pca.scores[sel, 0] / pca.sigma[0], pca.scores[sel, 1] / pca.sigma[1],
                       s=24, color=colours(j % 10), label=str(value))
        ax.axhline(0, color="0.8", lw=0.8, zorder=0)
        ax.axvline(0, color="0.8", lw=0.8, zorder=0)
        ax.legend(frameon=False, title="group")
    ax.set_xlabel(f"mode 1 score (sigma; {100 * pca.explained[0]:.1f}%)")
    if len(pca.explained) > 1:
        ax.set_ylabel(f"mode 2 score (sigma; {100 * pca.explained[1]:.1f}%)")
    _save(fig, path, plt)


def null_max(test, path, plt):
    """The group test's maximum statistic under relabeling, its 5% threshold and the observed."""
    fig, ax = plt.subplots(figsize=(5, 3.4))
    name = "T^2" if test.test == "hotelling" else "|t|"
    ax.hist(test.max_null, bins=60, color="0.6")
    threshold = np.quantile(test.max_null, 0.95)
    observed = np.abs(test.statistic).max()
    ax.axvline(threshold, color="#4477aa", label=f"FWE 5% threshold {threshold:.3g}")
    ax.axvline(observed, color="#cc3311", label=f"observed max {observed:.3g}")
    ax.set_xlabel(f"maximum of {name} over the surface, under relabeling")
    ax.set_ylabel("relabelings")
    ax.legend(frameon=False, fontsize=8)
    _save(fig, path, plt)


def draw_surface(ax, V, F, colour=(0.75, 0.75, 0.75, 1.0), elev=25, azim=-60):
    """Draws the triangle mesh (V, F) on the matplotlib 3-D axes ax, Lambert-shaded from the
    viewing direction; colour is one RGBA or one per face (M, 4)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # matplotlib: only reports need it

    tri = V[F]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    e, a = np.radians(elev), np.radians(azim)
    view = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    shade = 0.45 + 0.55 * np.abs(normal @ view)
    rgba = np.broadcast_to(np.asarray(colour, dtype=float), (len(F), 4)).copy()
    rgba[:, :3] *= shade[:, None]
    ax.add_collection3d(Poly3DCollection(tri, facecolors=rgba, edgecolor="none"))
    lo, hi = V.min(axis=0), V.max(axis=0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2
    for setter, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
        setter(m - half, m + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev, azim)
    ax.set_axis_off()


def significance_colours(p, F, alpha, n_perm, plt):
    """Per-face RGBA: -log10 p on a ramp where p < alpha (a face takes its most significant
    vertex), grey elsewhere; and the ramp's (cmap, low, top) for a colour bar."""
    value = -np.log10(np.clip(p, 1e-300, 1))
    low, top = -np.log10(alpha), max(-np.log10(alpha) + 0.5, -np.log10(1 / (n_perm + 1)))
    cmap = plt.get_cmap("YlOrRd")
    face = value[F].max(axis=1)
    colour = np.where((face >= low)[:, None],
                      cmap(0.25 + 0.75 * np.clip((face - low) / (top - low), 0, 1)),
                      np.array([0.75, 0.75, 0.75, 1.0]))
    return colour, (cmap, low, top)


def significance_map(mean, faces, test, alpha, path, plt):
    """Two opposite views of the mean surface coloured by -log10 p_fwe (matplotlib)."""
    colour, (cmap, low, top) = significance_colours(test.p_fwe, faces, alpha, test.n_perm, plt)
    fig = plt.figure(figsize=(9, 4))
    for j, azim in enumerate((-60, 120)):
        draw_surface(fig.add_axes([0.43 * j, 0.0, 0.43, 1.0], projection="3d"), mean, faces,
                     colour, azim=azim)
    cax = fig.add_axes([0.89, 0.2, 0.02, 0.6])
    fig.colorbar(plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(low, top)), cax=cax,
                 label=f"-log10 p_fwe (grey: p_fwe >= {alpha})")
    _save(fig, path, plt, dpi=110, tight=False)


def evaluation(q, path, plt):
    """The shape model's quality curves (Study.evaluate's dict q) over the number of modes."""
    k = np.arange(1, len(q["compactness"]) + 1)
    fig, ax = plt.subplots(1, 3, figsize=(11, 3.2))
    ax[0].plot(k, q["compactness"], "o-", ms=3, color="#4477aa")
    ax[0].set_ylabel("compactness (cumulative variance)")
    for j, name in ((1, "generalization"), (2, "specificity")):
        ax[j].plot(k, q[name], "o-", ms=3, color="#4477aa", label="point to point")
        ax[j].plot(k, q[name + "_surface"], "s-", ms=3, color="#cc6677", label="point to surface")
        ax[j].set_ylabel(f"{name} (unit RMS radius)")
        ax[j].legend(frameon=False, fontsize=8)
    for a in ax:
        a.set_xlabel("modes")
    _save(fig, path, plt)


def regression(shapes, faces, column, at, percentiles, path, plt):
    """The fitted shapes at the column's values `at` (its `percentiles`), side by side."""
    fig = plt.figure(figsize=(3.2 * len(at), 3.4))
    for j, (value, S) in enumerate(zip(at, shapes)):
        ax = fig.add_subplot(1, len(at), j + 1, projection="3d")
        draw_surface(ax, S, faces)
        ax.set_title(f"{column} = {value:.4g} (p{percentiles[j]})", fontsize=9)
    _save(fig, path, plt, dpi=110, tight=False)


def classification(res, groups, a, b, method, path, plt):
    """The permuted accuracies against the observed, and the out-of-fold scores of the
    subjects of groups a and b (`groups`: their labels, as str, in the scores' order)."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2))
    ax1.hist(res.null, bins=np.linspace(0, 1, 22), color="0.6")
    ax1.axvline(res.accuracy, color="#cc3311", label=f"observed {res.accuracy:.2f}")
    ax1.set_xlabel("accuracy under permuted labels")
    ax1.legend(frameon=False, fontsize=8)
    for j, g in enumerate((str(a), str(b))):
        sel = groups == g
        ax2.scatter(res.scores[sel], np.full(sel.sum(), j), label=g, s=20)
    ax2.axvline(0, color="0.7")
    ax2.set_yticks([0, 1], [str(a), str(b)])
    ax2.set_xlabel(f"out-of-fold {method} score (positive: {a})")
    _save(fig, path, plt, dpi=110)

