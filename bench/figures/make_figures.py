"""The paper's figures 1, 7, 8, 9/10 and 11 on the shared meshes, rendered headless by Blender.

    python3 bench/figures/make_figures.py [fig1 fig7 fig8 fig9 fig10 fig11]   # default: all

Each figure: the numbers are computed here with spharm_tools (pip Python), the panels are
saved as one .npz in a temporary folder (never in the repository: they hold mesh data), then
bench/figures/render.py draws them side by side in Blender's Workbench under Xvfb:
    xvfb-run -a -s "-screen 0 1600x900x24" blender -b --factory-startup --python-exit-code 1 \
        --python bench/figures/render.py -- PANELS.npz bench/figures/out/<fig>.png
  fig1   bunny_closed_37k: the surface, its reconstructions at degrees 1, 5 (on a 20 x 40
         latitude-longitude grid) and 10, 15 (on a level-3 icosphere); its sphere map and the
         two sampling meshes (the paper's fig. 1 (a)-(h)).
  fig7   four models and their reconstructions at degrees 10, 20 and 85 (E_a under each).
  fig8   bunny_closed_37k at degree 85 resampled on icospheres (levels 1-4) and on
         latitude-longitude grids.
  fig9   a cortical pair (fsaverage5 white to pial, 22 landmarks) before and after R-HSTPS:
         top row the objects (coloured by a checkerboard of their sphere coordinates, so equal
         colours mean corresponding parameter points), bottom row the spheres (coloured by the
         object's distance from its centre, a stand-in for the paper's bump map); landmarks blue.
  fig10  the same for a graphics pair (cow_2904 to bull_6k, 8 landmarks, our maps).
  fig11  morphs template -> individual with the individual's original map and with its
         registered map, for both pairs.
Needs ../shared, Blender and xvfb-run (each missing piece is reported and the figure skipped).
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.append(str(ROOT / "addon"))  # after PYTHONPATH
sys.path.append(str(ROOT / "bench"))
from bench_tables import coeff_file  # noqa: E402  (its exact fits, reused when cached)
DATA = ROOT / ".." / "shared" / "data"
OUT = HERE / "out"
WORK = Path(tempfile.gettempdir()) / "spharm-figures"

# View frames (rows: screen right, screen up, towards the viewer) per model, in its own axes.
FRONT = np.eye(3)
VIEWS = {
    "bunny_closed_37k": FRONT, "horse_48k": np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], float), "armadillo_43k": FRONT, "igea_134k": FRONT,
    "cortex_lh": np.array([[0, -1, 0], [0, 0, 1], [-1, 0, 0]], float),  # lateral view, RAS
    "cow_bull": FRONT,
}


def sp():
    import spharm_tools.core as core
    return core


def unit(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def mesh(name):
    V, F = sp().load_mesh(DATA / "meshes" / f"{name}.ply")
    return np.asarray(V, float), np.asarray(F)


def sphere(name):
    return unit(np.asarray(sp().load_mesh(DATA / "spheres" / f"{name}.ply")[0], float))


def our_map(name, V, F):
    """sp.parameterize's map, cached across figures in WORK."""
    f = WORK / f"{name}_sphere.npy"
    if not f.exists():
        print(f"  sp.parameterize({name}) ...", flush=True)
        np.save(f, unit(sp().parameterize(V, F)))
    return np.load(f)


def position_colours(V):
    return (V - V.min(axis=0)) / np.ptp(V, axis=0).max() * 0.8 + 0.1


def checker(S, n=8):
    """Two-colour checkerboard of the sphere coordinates (n cells over pi in theta and phi)."""
    th = np.arccos(np.clip(S[:, 2], -1, 1))
    ph = np.mod(np.arctan2(S[:, 1], S[:, 0]), 2 * np.pi)
    k = (np.floor(th / np.pi * n) + np.floor(ph / np.pi * n)).astype(int) % 2
    return np.where(k[:, None] == 1, [0.95, 0.55, 0.15], [0.95, 0.95, 0.9])


def bump(V):
    r = np.linalg.norm(V - V.mean(axis=0), axis=1)
    g = (r - r.min()) / np.ptp(r)
    return np.stack([0.25 + 0.7 * g, 0.3 + 0.6 * g, 0.35 + 0.4 * g], axis=1)


def blender_env():
    """The environment for Debian's Blender: it embeds the system Python and finds its home
    from the first python3 on PATH, so a pip/pyenv interpreter's folders (and PYTHONPATH)
    would hide Debian's numpy from it."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH" and not k.startswith("PYENV")}
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if ".pyenv" not in p and not p.startswith(sys.prefix))
    return env


class Figure:
    def __init__(self, name, rows, cols, title, cell_px=300):
        self.name, self.d, self.n = name, dict(rows=rows, cols=cols, title=title, cell_px=cell_px), 0

    def panel(self, r, c, V, F, label="", view=FRONT, colours=None, points=None):
        i, self.n = self.n, self.n + 1
        self.d.update({f"V{i}": V @ view.T, f"F{i}": np.asarray(F, np.int32), f"cell{i}": [r, c],
                       f"label{i}": label})
        if colours is not None:
            self.d[f"C{i}"] = colours
        if points is not None:
            self.d[f"P{i}"] = points @ view.T

    def render(self):
        blender, xvfb = shutil.which("blender"), shutil.which("xvfb-run")
        if not (blender and xvfb):
            print(f"{self.name}: skipped (needs blender and xvfb-run on PATH)")
            return None
        npz = WORK / f"{self.name}.npz"
        np.savez(npz, **self.d)
        OUT.mkdir(exist_ok=True)
        png = OUT / f"{self.name}.png"
        if png.exists():
            png.unlink()
        env = blender_env()
        p = subprocess.run([xvfb, "-a", "-s", "-screen 0 1600x900x24", blender, "-b", "--factory-startup",
                            "--python-exit-code", "1", "--python", str(HERE / "render.py"), "--",
                            str(npz), str(png)], capture_output=True, text=True, env=env)
        if p.returncode or not png.exists():  # Blender may exit 0 without writing (NOTES 9)
            print(f"{self.name}: render failed:\n{p.stdout[-1500:]}\n{p.stderr[-1500:]}")
            return None
        shrink(png)
        print(f"wrote {png} ({png.stat().st_size // 1024} KB)")
        return png


def shrink(png, colours=256):
    """Palette PNG (the renders have few distinct colours) to keep committed images small."""
    try:
        from PIL import Image
    except ImportError:
        return
    with Image.open(png) as im:
        q = im.convert("RGB").quantize(colors=colours, method=Image.Quantize.MEDIANCUT,
                                       dither=Image.Dither.NONE)
    q.save(png, optimize=True)


def fit(V, S, L, surface=None, map_label=None):
    """Exact fit at degree L and its E_a; bench_tables.py's cached coefficients when it has
    run on the same surface and map in this temporary folder."""
    core = sp()
    f = coeff_file(surface, map_label, L) if surface else None
    if f is not None and f.exists():
        C = np.load(f)
    else:
        C = core.expand(V, S, L)
    return C, core.reconstruction_error(V, core.reconstruct(C, S))[1]


# ------------------------------------------------------------------ figures

def fig1():
    core = sp()
    V, F = mesh("bunny_closed_37k")
    S = sphere("bunny_closed_37k_sphere_praunhoppe")
    G, GF = (np.asarray(a) for a in core.latlong_grid(20, 40))
    I, IF = (np.asarray(a) for a in core.icosphere(3))
    fg = Figure("fig1", 2, 5, "Fig. 1: bunny_closed_37k (Praun-Hoppe map) and its SPHARM reconstructions")
    fg.panel(0, 0, V, F, "(a) surface, 37706 vertices", colours=position_colours(V))
    for c, (L, X, XF, what) in enumerate([(1, G, GF, "20x40 grid"), (5, G, GF, "20x40 grid"),
                                          (10, I, IF, "icosphere 3"), (15, I, IF, "icosphere 3")]):
        # each degree fitted on its own (the exact fit at L, not a truncation of the L=15 fit)
        Ck = core.expand(V, S, L)
        fg.panel(0, c + 1, core.reconstruct(Ck, X), XF, f"({'bcde'[c]}) degree {L}, {what}")
    fg.panel(1, 0, S, F, "(f) sphere map", colours=position_colours(V))
    fg.panel(1, 1, G, GF, "(g) 20x40 lat-long grid")
    fg.panel(1, 2, I, IF, "(h) icosphere level 3")
    fg.d["flat"] = 1
    return fg.render()


def fig7():
    rows = [("bunny_closed_37k", "bunny_closed_37k_sphere_praunhoppe", "Praun-Hoppe"),
            ("horse_48k", "horse_48k_sphere_praunhoppe", "Praun-Hoppe"),
            ("armadillo_43k", "armadillo_43k_sphere_praunhoppe", "Praun-Hoppe"),
            ("igea_134k", None, "ours")]
    fg = Figure("fig7", len(rows), 4, "Fig. 7: models and their reconstructions at degrees 10, 20, 85 (exact fit)",
                cell_px=240)
    for r, (name, sph, lab) in enumerate(rows):
        V, F = mesh(name)
        S = sphere(sph) if sph else our_map(name, V, F)
        view = VIEWS[name]
        fg.panel(r, 0, V, F, f"{name} ({lab} map)", view)
        for c, L in enumerate((10, 20, 85)):
            t = time.perf_counter()
            C, ea = fit(V, S, L, name, lab)
            print(f"  {name} L={L}: E_a {ea:.2e} ({time.perf_counter() - t:.0f} s)", flush=True)
            fg.panel(r, c + 1, sp().reconstruct(C, S), F, f"degree {L}: E_a {ea:.2e}", view)
    return fg.render()


def fig8():
    core = sp()
    V, F = mesh("bunny_closed_37k")
    S = sphere("bunny_closed_37k_sphere_praunhoppe")
    C, _ = fit(V, S, 85, "bunny_closed_37k", "Praun-Hoppe")
    fg = Figure("fig8", 2, 4, "Fig. 8: bunny_closed_37k, degree 85, resampled on icospheres (top) and lat-long grids (bottom)")
    for c, lev in enumerate((1, 2, 3, 4)):
        X, XF = (np.asarray(a) for a in core.icosphere(lev))
        fg.panel(0, c, core.reconstruct(C, X), XF, f"icosphere {lev}: {len(X)} vertices")
    for c, (nt, npf) in enumerate(((10, 20), (20, 40), (40, 80), (80, 160))):
        X, XF = (np.asarray(a) for a in core.latlong_grid(nt, npf))
        fg.panel(1, c, core.reconstruct(C, X), XF, f"{nt}x{npf} grid: {len(X)} vertices")
    fg.d["flat"] = 1
    return fg.render()


def pairs():
    """(label, template (V, F, S), individual (V aligned to the template, F, S), landmark
    indices (template, individual), view, degree) for the two registration pairs."""
    core = sp()
    out = []
    idx = np.array(json.loads((ROOT / "data" / "landmarks" / "fsaverage5_lh_landmarks.json").read_text())["fsaverage5_lh"])
    Vp, F = mesh("fsaverage5_pial_lh")
    Vw, _ = mesh("fsaverage5_white_lh")
    out.append(("fsaverage5 white (Praun-Hoppe map) to pial (FreeSurfer map)",
                (Vp, F, sphere("fsaverage5_sphere_lh")),
                (core.align_landmarks(Vw, Vw[idx], Vp[idx])[0], F, sphere("fsaverage5_white_lh_sphere_praunhoppe")),
                (idx, idx), VIEWS["cortex_lh"], 40, "cortex"))
    lm = json.loads((ROOT / "data" / "landmarks" / "cow_bull_landmarks.json").read_text())
    Vb, Fb = mesh("bull_6k")
    Vc, Fc = mesh("cow_2904")
    ib, ic = np.array(lm["bull_6k"]), np.array(lm["cow_2904"])
    out.append(("cow_2904 to bull_6k (our maps)", (Vb, Fb, our_map("bull_6k", Vb, Fb)),
                (core.align_landmarks(Vc, Vc[ic], Vb[ib])[0], Fc, our_map("cow_2904", Vc, Fc)),
                (ib, ic), VIEWS["cow_bull"], 20, "cow"))  # 2904 vertices: from degree 25 the fit overshoots between samples
    return out


def registered(pair):
    _, (Vt, Ft, St), (Vi, Fi, Si), (it, ii), _, _, _ = pair
    r = sp().register_landmarks(Si, Fi, ii, St[it], "r-hstps")
    return r


def fig_registration(which, name, title):
    pair = [p for p in pairs() if p[6] == which][0]
    label, (Vt, Ft, St), (Vi, Fi, Si), (it, ii), view, _, _ = pair
    r = registered(pair)
    c = r.costs
    fg = Figure(name, 2, 3, f"{title}: {label}")
    fg.panel(0, 0, Vt, Ft, "template", view, checker(St), Vt[it])
    fg.panel(0, 1, Vi, Fi, "individual, original map", view, checker(Si), Vi[ii])
    fg.panel(0, 2, Vi, Fi, "individual, after R-HSTPS", view, checker(r.sphere), Vi[ii])
    fg.panel(1, 0, St, Ft, "template map", view, bump(Vt), St[it])
    fg.panel(1, 1, Si, Fi, "original map", view, bump(Vi), Si[ii])
    fg.panel(1, 2, r.sphere, Fi, f"registered: ADC ({c['adc_avg']:.2f}, {c['adc_worst']:.2f}), "
             f"LDC ({c['ldc_avg']:.2f}, {c['ldc_worst']:.2f})", view, bump(Vi), r.sphere[ii])
    return fg.render()


def fig11():
    core = sp()
    I, IF = (np.asarray(a) for a in core.icosphere(5))
    ts = (0.0, 0.25, 0.5, 0.75, 1.0)
    fg = Figure("fig11", 4, len(ts), "Fig. 11: morphing template -> individual, original (odd rows) vs registered (even rows) maps",
                cell_px=210)
    for k, pair in enumerate(pairs()):
        label, (Vt, Ft, St), (Vi, Fi, Si), _, view, L, _ = pair
        Ct = core.expand(Vt, St, L)
        r = registered(pair)
        for j, (Si_, what) in enumerate(((Si, "original"), (r.sphere, "registered"))):
            Ci = core.expand(Vi, Si_, L)
            for c, t in enumerate(ts):
                fg.panel(2 * k + j, c, core.reconstruct((1 - t) * Ct + t * Ci, I), IF,
                         f"{label.split(' ')[0]} {what}, t={t:.2f}" if c == 0 else f"t={t:.2f}", view)
    return fg.render()


FIGURES = {"fig1": fig1, "fig7": fig7, "fig8": fig8,
           "fig9": lambda: fig_registration("cortex", "fig9", "Fig. 9"),
           "fig10": lambda: fig_registration("cow", "fig10", "Fig. 10"),
           "fig11": fig11}


def main():
    names = sys.argv[1:] or list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        print(f"unknown figure(s) {unknown}: choose from {list(FIGURES)}")
        return 2
    if not DATA.is_dir():
        print(f"skipped: {DATA} is absent (the shared meshes live beside the repository)")
        return 0
    WORK.mkdir(exist_ok=True)
    for n in names:
        t = time.perf_counter()
        print(f"{n} ...", flush=True)
        FIGURES[n]()
        print(f"{n}: {time.perf_counter() - t:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
