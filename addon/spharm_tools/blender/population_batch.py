"""Headless population view: batch.py dispatches here when --study is given.

    blender --background --factory-startup --python-exit-code 1 \
        --python addon/spharm_tools/batch.py -- --study STUDY \
        [--stats COLUMN:A:B] [--n-perm N] [--output X.blend] [--renders DIR]
        [--regress COLUMN [--regress-label LABEL]] [--glm COLUMN [--tfce]]
        [--classify COLUMN:A:B [--method lda]]

Builds a .blend with the study's mean shape (mode shape keys driven by "Mode k (sigma)",
mode 1 keyframed as a sweep), its subjects as a population morph and as objects (template
first), and, with --stats, the group test as colour attributes and material on the mean.
--renders DIR writes, with Cycles on the CPU: mean.png, mode{k}_m2.png, mode{k}_0.png,
mode{k}_p2.png (k = 1..3, mode k at -2, 0 and +2 sigma), and with --stats significance.png
(-log10 p_fwe) and its colour bar significance_legend.png. --regress adds the column's
trajectory object (slider named --regress-label, default the column) and, with --renders,
regress_p10.png, regress_p50.png, regress_p90.png (the fitted shape at the column's 10th,
50th and 90th percentile); --glm paints the GLM's maps instead of the group test's (and
renders them as significance.png); --classify adds the discriminant's direction key. One
line per step; exit code 1 on failure.
"""
import argparse
import sys
from pathlib import Path

import bpy
import numpy as np

from ..errors import SpharmError
from ..population.report_renders import RENDER_MODES, SIGMAS  # the renders the report shows
from . import morph, population
from .jobs import say
from .render import setup_render


def parse_args(argv):
    p = argparse.ArgumentParser(prog="batch.py --study", description="spharm-tools headless "
                                "population view (arguments after blender's `--`)")
    p.add_argument("--study", required=True, help="study folder made by `spharm-tools cohort`")
    p.add_argument("--modes", type=int, default=3, help="PCA modes as shape keys (default %(default)s)")
    p.add_argument("--procrustes", default=None, help="alignment before the PCA (default: the "
                   "statistics layer's)")
    p.add_argument("--subjects", default="both", choices=population.SUBJECT_MODES,
                   help="subjects as shape keys of the mean, as objects, both (default) or none")
    p.add_argument("--frames-per-subject", type=int, default=population.FRAMES_PER_SUBJECT)
    p.add_argument("--sweep-frames", type=int, nargs=2, default=population.SWEEP_FRAMES,
                   metavar=("START", "END"), help="frames of mode 1's sweep 0, +3, -3, 0 sigma")
    p.add_argument("--stats", metavar="COLUMN:A:B", help="group test of COLUMN's values A and B")
    p.add_argument("--statistic", default=None, help="hotelling or normal_t (default: the "
                   "statistics layer's)")
    p.add_argument("--n-perm", type=int, default=None, help="permutations (default: the "
                   "statistics layer's)")
    p.add_argument("--covariates", default="", help="comma-separated columns regressed out")
    p.add_argument("--test-procrustes", default=None, help="alignment before the group test "
                   "(default: the study's)")
    p.add_argument("--shrinkage", type=float, default=None, help="Hotelling's covariance "
                   "shrinkage (default: the study's)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--regress", metavar="COLUMN", help="trajectory of a numeric column")
    p.add_argument("--regress-label", help="the trajectory slider's name (default: the column)")
    p.add_argument("--glm", metavar="COLUMN", help="per-point GLM of a column (maps on the mean)")
    p.add_argument("--tfce", action="store_true", help="the GLM's family-wise p by TFCE")
    p.add_argument("--classify", metavar="COLUMN:A:B", help="classification of A against B")
    p.add_argument("--method", default="lda", help="the classifier (default %(default)s)")
    p.add_argument("--alpha", type=float, default=population.view.ALPHA,
                   help="significance level marked on the maps (default %(default)s)")
    p.add_argument("--output", help=".blend to write (default: STUDY.blend beside the study)")
    p.add_argument("--renders", metavar="DIR", help="folder for the renders (PNG)")
    p.add_argument("--engine", default="CYCLES", choices=("CYCLES", "WORKBENCH"),
                   help="CYCLES renders without a display; WORKBENCH needs one (xvfb-run)")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples (default %(default)s)")
    p.add_argument("--resolution", type=int, nargs=2, default=(480, 360), metavar=("X", "Y"))
    return p.parse_args(argv)


def parse_stats(spec):
    """(column, a, b) of "COLUMN:A:B"."""
    parts = str(spec).split(":")
    if len(parts) != 3 or not all(parts):
        raise SpharmError(f"--stats must read COLUMN:A:B (e.g. group:a:b), got {spec!r}")
    return tuple(parts)


def _given(**options):
    """The options that were given (None: leave the library's default)."""
    return {k: v for k, v in options.items() if v not in (None, "", ())}


def run(args):
    study_path = Path(args.study).resolve()
    stats = parse_stats(args.stats) if args.stats else None
    bpy.ops.wm.read_homefile(use_empty=True)
    mean = population.load_study(str(study_path), args.modes, args.subjects,
                                 frames_per_subject=args.frames_per_subject,
                                 sweep_frames=args.sweep_frames, **_given(procrustes=args.procrustes))
    info = mean[population.STUDY_KEY]
    study = population.open_study(str(study_path))
    say("study", f"{study_path}: {info['subjects']} done subjects, {len(mean.data.vertices)} "
                 "points on the sampling mesh")
    say("pca", f"{info['modes']} modes, explained " +
               ", ".join(f"{100 * e:.1f}%" for e in info["explained"]))
    names = [o.name for o in bpy.data.objects if o != mean]
    say("objects", f"{mean.name} (modes {', '.join(k.name for k in mean.data.shape_keys.key_blocks[1:])})"
                   + (f"; {len(names)} more: {', '.join(names[:4])}{' ...' if len(names) > 4 else ''}" if names else ""))
    covariates = tuple(c.strip() for c in args.covariates.split(",") if c.strip())
    if stats:
        population.group_test(mean, *stats, alpha=args.alpha, show=None, **_given(
            statistic=args.statistic, n_perm=args.n_perm, covariates=covariates, seed=args.seed,
            procrustes=args.test_procrustes, shrinkage=args.shrinkage))
        t = mean[population.TEST_KEY]
        say("stats", f"{stats[0]} {stats[1]} ({t.get('n_a', '?')}) vs {stats[2]} ({t.get('n_b', '?')}): "
                     f"{t['significant_fwe']} of {len(mean.data.vertices)} points at p_fwe < {args.alpha:g} "
                     f"(min {t['min_p_fwe']:.3g}), {t['significant_fdr']} at p_fdr < {args.alpha:g}, "
                     f"max statistic {t['max_statistic']:.4g}")
    trajectory = None
    if args.regress:
        job = population.RegressJob(mean, args.regress, covariates, args.regress_label)
        trajectory = job.finish(job.run())
        info = trajectory[population.TRAJECTORY_KEY]
        say("regress", f"{trajectory.name}: slider {info['label']!r} over "
                       + ", ".join(f"{v:.4g}" for v in info["values"]))
    if args.glm:
        job = population.LinearModelJob(mean, args.glm, "glm", alpha=args.alpha, show=None, **_given(
            statistic=args.statistic, n_perm=args.n_perm, covariates=covariates, seed=args.seed,
            procrustes=args.test_procrustes, shrinkage=args.shrinkage, tfce=args.tfce or None))
        t = job.finish(job.run())
        say("glm", f"{args.glm}: {int((t.p_fwe < args.alpha).sum())} of {len(t.p)} points at "
                   f"p_fwe < {args.alpha:g}{' (TFCE)' if args.tfce else ''}")
    if args.classify:
        column, a, b = parse_stats(args.classify)
        job = population.ClassifyJob(mean, column, a, b, method=args.method,
                                     **_given(n_perm=args.n_perm and min(args.n_perm, 1000), seed=args.seed))
        res = job.run()
        job.finish(res)
        say("classify", f"{column} {a} vs {b}, {args.method}: accuracy {res.accuracy:.3f}, "
                        f"p {res.p_value:.3g}")
    stats = stats or (("glm",) if args.glm else None)
    scene = bpy.context.scene
    plain = None
    if args.renders:
        for o in bpy.data.objects:
            o.hide_render = o != mean
        if trajectory is not None:
            trajectory.location = mean.location
        setup_render(scene, mean, args)
        scene.view_settings.view_transform = 'Standard'  # colours as the legend shows them
        plain = mean.data.materials[0]
    if stats:
        population.show_statistic(mean, "p_fwe")
    if trajectory is not None and args.renders:
        trajectory.data.materials.append(plain)
    out = Path(args.output).resolve() if args.output else study_path.with_suffix(".blend")
    out.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(out))
    say("save", str(out))
    if args.renders:
        render_all(scene, mean, plain, Path(args.renders).resolve(), bool(stats))
        if trajectory is not None:
            render_trajectory(scene, mean, trajectory, Path(args.renders).resolve())


def render_trajectory(scene, mean, trajectory, folder):
    """regress_p10.png, regress_p50.png, regress_p90.png: the trajectory object (in the
    mean's place, the mean hidden) at the column's percentiles."""
    info = trajectory[population.TRAJECTORY_KEY]
    for fc in morph.fcurves(trajectory):   # hold the slider where the renders put it
        fc.mute = True
    mean.hide_render, trajectory.hide_render = True, False
    column = population.open_study(mean[population.STUDY_KEY]["path"]).table()[info["column"]]
    for q in population.view.RENDER_PERCENTILES:
        population.set_trajectory(trajectory, float(np.nanpercentile(column.astype(float), q)))
        render_still(scene, folder / f"regress_p{q}.png")
    mean.hide_render, trajectory.hide_render = False, True


def render_all(scene, mean, plain, folder, stats):
    """The still renders of the mean, of modes 1-3 at -2, 0, +2 sigma and of the
    significance map with its legend."""
    folder.mkdir(parents=True, exist_ok=True)
    materials = mean.data.materials
    shown = materials[0]
    materials[0] = plain
    for fc in population.mode_fcurves(mean):  # hold the modes where the renders put them
        fc.mute = True
    modes = mean[population.STUDY_KEY]["modes"]
    for k in range(1, modes + 1):
        population.set_mode(mean, k, 0.0)
    render_still(scene, folder / "mean.png")
    for k in range(1, min(RENDER_MODES, modes) + 1):
        for tag, sigma in SIGMAS:
            population.set_mode(mean, k, sigma)
            render_still(scene, folder / f"mode{k}_{tag}.png")
        population.set_mode(mean, k, 0.0)
    if modes < RENDER_MODES:
        say("render", f"the study has {modes} modes: no renders of mode"
                      + (f" {RENDER_MODES}" if modes + 1 == RENDER_MODES else f"s {modes + 1}-{RENDER_MODES}"))
    if stats:
        materials[0] = shown
        render_still(scene, folder / "significance.png")
        for legend in population.render_legends(scene, folder / "significance.png"):
            say("render", str(legend))
    else:
        say("render", "no --stats: no significance map")


def render_still(scene, path):
    """Render the current frame to path; checks the file (Blender exits 0 when rendering
    fails)."""
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    if not path.is_file() or path.stat().st_size == 0:
        raise SpharmError(f"rendering wrote no image at {path}")
    say("render", str(path))


def main(argv=None):
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    args = parse_args(argv)
    try:
        run(args)
    except (SpharmError, OSError) as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        return 1
    return 0
