"""Power with a known truth: every correspondence chain on planted-bump cohorts (issue 22).

Each cohort: synthetic.planted_bump_cohort (n + n subjects on icosphere level 4 meshes, smooth
random fields of scale --noise, group b with a bump of the given height, random rotations,
shuffled vertices), with --landmarks landmark vertices carried through the shuffle or none.
Chains, each a sp.run_cohort (template s00, --degree, sampling --level, workers=0):
  without landmarks: "template" (foe+shrec+refine against s00), "groupwise" (the same study,
      then population.groupwise.run: refine against the mean until it settles);
  with landmarks: "r-hstps" (the landmark chain alone, landmark_refine=False), "r-hstps+refine"
      (landmarks held in the refinement), "+groupwise" (that study, then the group-wise pass);
  "truth": the same test on the generating correspondents (PlantedCohort.truth).
Per chain: Hotelling's T^2 (the study's default: no re-alignment, shrinkage 0.1; the truth:
inference.group_test's defaults, as bench_planted's oracle), --perms relabelings, p_fwe < 0.05: Dice with the planted region (bump >= 0.5) and with the wider one (bump >= 0.3),
the share of the planted region found, the points significant in the bump's tail (outside
that region but within the far radius: real displacement, from half the peak down) and far
(over FAR radii) from the bump; the sliding error: each subject's points
fitted (similarity) onto its true correspondents, placed on its generated mesh and read back on
the base shape, RMS distance to the truth's base points (over subjects, in units of the base
shape's RMS radius) and the bump's own (that RMS over the planted region in group b less
in group a: how far a chain slides the bump's points beyond its sliding anywhere); for
landmark chains the largest landmark residual (rad).
A height of 0 is a null cohort (Dice 0 by definition; any significant point is far).

    PYTHONPATH=addon python3 bench/bench_correspondence.py --out bench/results/correspondence.md

With --hippo FOLDER (SPHARM-MAT's cohort, ../shared/data/cohorts/spharmmat_hippo) it instead
evaluates three correspondences of its ten hippocampi on the same icosphere (level --level,
degree 15) by sp.shape_model_quality: SPHARM-MAT's (its CALD maps of des/, FOE-aligned, as
bench_stats_hippo.py), ours (sp.run_cohort's default chain) and unregistered (our own maps,
register="none"); with --groupwise also ours with the group-wise pass.
"""
import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "addon"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import spharm_tools.core as sp  # noqa: E402
from spharm_tools.population import groupwise, inference, pipeline  # noqa: E402
from spharm_tools.population.store import StudyWriter  # noqa: E402
from spharm_tools.population.synthetic import (FAR, _on_mesh, closest_points, dice,  # noqa: E402
                                               planted_bump_cohort)
from spharm_tools.correspondence import _kabsch  # noqa: E402


def write(title, t0, load0, intro, lines, out):
    """The results file: title, the command as run, date, duration and load, intro lines,
    the table lines; written to out (when given) and printed."""
    head = [f"# {title}", "", f"Command: `PYTHONPATH=addon python3 {' '.join(sys.argv)}` "
            f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {time.time() - t0:.0f} s, load "
            f"average {load0[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at the end).", ""]
    text = "\n".join(head + intro + lines) + "\n"
    if out:
        Path(out).write_text(text)
    print(text)


def sliding(coh, study, planted):
    """RMS sliding error over subjects and points, in units of the base shape's RMS radius:
    each template point placed on the template's generated mesh (closest point: face and
    barycentric coordinates), the same mesh point on subject i is its true correspondent;
    subject i's points, fitted onto those by a similarity (SHREC scales), are placed on its generated mesh in turn,
    and both are read back on the base shape. Also the bump's own: the RMS sliding over the
    planted region (mask of the template's points) in group b less that in group a (what a
    chain slides the bump's points by beyond its sliding anywhere)."""
    base = coh.base
    scale = np.sqrt(np.mean(np.sum((base - base.mean(axis=0)) ** 2, axis=1)))
    frame = study.template()
    mesh = (coh.X[0] @ coh.rotations[0].T - np.asarray(frame["frame_center"])) @ np.asarray(frame["frame_rotation"]).T
    f0, b0, _ = closest_points(study.template_points(), mesh, coh.F)
    x0 = _on_mesh(base, coh.F, f0, b0)
    err = []
    for X, P in zip(coh.X, study.points()):
        T = _on_mesh(X, coh.F, f0, b0)
        P = P * np.sqrt(np.sum((T - T.mean(0)) ** 2) / np.sum((P - P.mean(0)) ** 2))   # SHREC scales
        Ro, t = _kabsch(P, T, np.ones(len(P)))
        f, b, _ = closest_points(P @ Ro.T + t, X, coh.F)
        err.append(np.sum((_on_mesh(base, coh.F, f, b) - x0) ** 2, axis=1))
    err = np.asarray(err)
    local = {grp: np.sqrt(np.mean(err[coh.groups == grp][:, planted])) for grp in ("a", "b")}
    return float(np.sqrt(np.mean(err)) / scale), float((local["b"] - local["a"]) / scale)


def measure(coh, study, where, perms):
    res = study.group_test("group", "a", "b", n_perm=perms)
    found = detections(coh, where, res.p_fwe < 0.05)
    t = study.table()
    lm = float(np.nanmax(t["landmark_residual"])) if "landmark_residual" in t else np.nan
    slide, bump_slide = sliding(coh, study, coh.regions(where)[0])
    return dict(found, slide=slide, bump_slide=bump_slide, lm=lm, method=str(t["method"][0]))


# A wider planted region (the bump from 0.3 of its peak), Dice's second column: the test on
# the true correspondence finds points down to about there, so half the peak alone marks
# a correspondence that finds more of the real displacement as wrong.
WIDE_LEVEL = 0.3


def detections(coh, where, significant):
    """Dice with the planted region (and with the wider one, from WIDE_LEVEL of the peak),
    the share of the planted region found, the significant points in the bump's tail
    (outside the planted region, within FAR radii: the displacement there is real, from
    half the peak down to about 1%) and those far from it."""
    planted, far = coh.regions(where)
    wide, _ = coh.regions(where, WIDE_LEVEL)
    return dict(dice=dice(significant, planted), dice_wide=dice(significant, wide),
                found=float(np.mean(significant[planted])) if planted.any() else np.nan,
                tail=int(np.sum(significant & ~planted & ~far)), far=int(np.sum(significant & far)))


def run_groupwise(src, dst):
    shutil.copytree(src, dst)
    study = sp.Study(dst)
    s = dict(study.settings, groupwise=True)
    writer = StudyWriter(dst, study.settings, study.fingerprint)
    Vs, Fs = study.sampling
    return groupwise.run(writer, s, Vs, Fs, lambda fn, items, *a: [fn(x, *a) for x in items],
                         print)


def one(seed, height, landmarks, args):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        coh = planted_bump_cohort(tmp / "c", args.n, noise=args.noise, height=height, seed=seed,
                                  landmarks=landmarks, base_coefficients=args.base_coefficients,
                                  profile=args.profile, radius=args.radius, field_degree=args.field_degree)
        base = dict(template="s00", degree=args.degree, level=args.level, workers=0, progress=False,
                    log=lambda m: None)
        cells = {}
        chains = ([("r-hstps", dict(landmark_refine=False)), ("r-hstps+refine", {})] if landmarks
                  else [("template", {})])
        where = None
        for name, kw in chains:
            t0 = time.time()
            sp.run_cohort(str(coh.manifest), str(tmp / name), **base, **kw)
            study = sp.Study(str(tmp / name))
            if where is None:
                _, where, true = coh.truth(study)
                res = inference.group_test(true, coh.groups, "a", "b", n_perm=args.perms)
                cells["truth"] = dict(detections(coh, where, res.p_fwe < 0.05), slide=0.0,
                                      bump_slide=0.0, lm=np.nan, method="truth")
            cells[name] = measure(coh, study, where, args.perms)
            cells[name]["seconds"] = time.time() - t0
        last = chains[-1][0]
        t0 = time.time()
        passes = run_groupwise(tmp / last, tmp / "gw")
        cells["+groupwise"] = measure(coh, sp.Study(str(tmp / "gw")), where, args.perms)
        cells["+groupwise"].update(seconds=time.time() - t0, passes=passes)
        return cells


def hippo(args):
    from bench_stats_hippo import spharmmat_points

    des = args.hippo / "des"
    Vs, F = (np.asarray(a) for a in sp.icosphere(args.level))
    t0 = time.time()
    ids, X_m = spharmmat_points(des, Vs)
    sets = {"SPHARM-MAT (CALD + FOE)": X_m}
    rows = ["id,mesh,group"] + [f"{i},{f.resolve()},{i[0]}" for i, f in zip(ids, sorted(des.glob("*_des.mat")))]
    chains = [("spharm-tools", {}), ("unregistered", dict(register="none"))]
    if args.groupwise:
        chains.insert(1, ("spharm-tools + group-wise", dict(groupwise=True)))
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "m.csv").write_text("\n".join(rows) + "\n")
        for name, kw in chains:
            sp.run_cohort(str(Path(tmp) / "m.csv"), str(Path(tmp) / name), degree=15, level=args.level,
                          workers=0, progress=False, log=lambda m: None, **kw)
            study = sp.Study(str(Path(tmp) / name))
            assert list(study.done) == ids
            sets[name + f" ({study.table()['method'][0]})"] = study.points()
    k = 3
    lines = [f"10 hippocampi, {len(Vs)} points, modes 1..{k}; distances at unit RMS radius.", "",
             "| correspondence | compactness, 1 / 2 / 3 modes | generalization, point to surface | "
             "generalization, point to point | specificity, point to surface | specificity, point to point |",
             "|---|---|---|---|---|---|"]
    f = lambda v: " / ".join(f"{x:.4f}" for x in v)
    for name, X in sets.items():
        q = sp.shape_model_quality(X, F, k_max=k, n_samples=args.samples)
        lines.append(f"| {name} | {f(q['compactness'])} | {f(q['generalization_surface'])} | "
                     f"{f(q['generalization'])} | {f(q['specificity_surface'])} | {f(q['specificity'])} |")
        print(lines[-1], flush=True)
    return lines, t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[16, 17, 18])
    ap.add_argument("--heights", type=float, nargs="+", default=[0.3, 0.2, 0.0])
    ap.add_argument("--landmarks", type=int, nargs="+", default=[0, 8])
    ap.add_argument("--n", type=int, default=12, help="subjects per group")
    ap.add_argument("--noise", type=float, default=0.04)
    ap.add_argument("--degree", type=int, default=15)
    ap.add_argument("--level", type=int, default=3)
    ap.add_argument("--perms", type=int, default=1000)
    ap.add_argument("--out", default=None)
    ap.add_argument("--base", type=Path, default=None,
                    help="coefficients of the cohorts' base shape (sp.load_coefficients; e.g. a "
                         "hippocampus of SPHARM-MAT's des/), instead of the bent ellipsoid")
    ap.add_argument("--profile", choices=("plateau", "gaussian"), default="plateau",
                    help="the bump's profile (synthetic.bump); the issue's cohorts: gaussian")
    ap.add_argument("--radius", type=float, default=0.35,
                    help="the bump's radius (rad; a Gaussian's standard deviation; the issue's: 0.25)")
    ap.add_argument("--field-degree", type=int, choices=(1, 2, 3), default=3,
                    help="degree of the smooth subject fields (the issue's: 2, linear and quadratic)")
    ap.add_argument("--hippo", type=Path, default=None, help="SPHARM-MAT's cohort folder: evaluate instead")
    ap.add_argument("--groupwise", action="store_true", help="with --hippo: also the group-wise pass")
    ap.add_argument("--samples", type=int, default=1000, help="with --hippo: specificity's random shapes")
    args = ap.parse_args()
    args.base_coefficients = sp.load_coefficients(str(args.base))[0] if args.base else None
    t0, load0 = time.time(), os.getloadavg()
    if args.hippo:
        lines, t0 = hippo(args)
        write("Correspondence quality on SPHARM-MAT's hippocampi (issue 22)", t0, load0, [], lines, args.out)
        return
    lines = [f"| landmarks | height | seed | chain | Dice | Dice, bump >= {WIDE_LEVEL:g} | planted found | tail | far | sliding | bump sliding, b - a | landmark residual (rad) | s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    summary = {}
    for lm in args.landmarks:
        for h in args.heights:
            for seed in args.seeds:
                cells = one(seed, h, lm, args)
                for name, c in cells.items():
                    row = [str(lm), f"{h:g}", str(seed), name + (f" ({c['passes']} passes)" if "passes" in c else ""),
                           f"{c['dice']:.2f}", f"{c['dice_wide']:.2f}", f"{c['found']:.2f}", str(c["tail"]), str(c["far"]),
                           f"{c['slide']:.4f}", f"{c['bump_slide']:+.4f}",
                           "" if np.isnan(c["lm"]) else f"{c['lm']:.2g}", f"{c.get('seconds', 0):.0f}"]
                    lines.append("| " + " | ".join(row) + " |")
                    print(lines[-1], flush=True)
                    summary.setdefault((lm, h, name), []).append(c)
    lines += ["", "Summary over seeds: Dice median (min-max); cohorts with any far point; sliding "
              "median; bump sliding (b - a) median; planted found and tail: medians.", "",
              f"| landmarks | height | chain | Dice | Dice, bump >= {WIDE_LEVEL:g} | planted found | tail | far in | sliding | bump sliding |",
              "|---|---|---|---|---|---|---|---|---|---|"]

    def spread(v):
        return f"{np.median(v):.2f} ({min(v):.2f}-{max(v):.2f})"
    for (lm, h, name), v in summary.items():
        lines.append(f"| {lm} | {h:g} | {name} | {spread([c['dice'] for c in v])} | "
                     f"{spread([c['dice_wide'] for c in v])} | "
                     f"{np.median([c['found'] for c in v]):.2f} | {np.median([c['tail'] for c in v]):.0f} | "
                     f"{sum(c['far'] > 0 for c in v)}/{len(v)} | {np.median([c['slide'] for c in v]):.4f} | "
                     f"{np.median([c['bump_slide'] for c in v]):+.4f} |")
    write("Correspondence chains against the truth (issue 22)", t0, load0,
          [f"{args.n} + {args.n} subjects, noise {args.noise:g}, degree {args.degree}, sampling level "
           f"{args.level}, {args.perms} relabelings. Bump: {args.profile}, radius {args.radius:g} rad, "
           f"smooth fields of degree {args.field_degree}. far: significant points over "
           f"{FAR[args.profile]:g} radii from the bump; sliding: RMS, in units of the base shape's "
           "RMS radius. Base shape: "
           + (f"{args.base.name} (scaled to the ellipsoid's RMS radius)" if args.base
              else "the bent ellipsoid") + ".", ""], lines, args.out)


if __name__ == "__main__":
    main()
