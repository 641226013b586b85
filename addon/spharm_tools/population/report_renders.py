"""The report's renders: the headless Blender child that draws them and what it must write.

The renders come from Debian's Blender, run headless on the add-on's batch.py:

    blender -b --python-exit-code 1 --python <addon>/spharm_tools/batch.py -- \\
        --study STUDY --stats COLUMN:A:B --n-perm N --renders DIR

which writes mean.png, mode{k}_m2.png, mode{k}_0.png, mode{k}_p2.png (k = 1, 2, 3),
significance.png and significance_legend.png into DIR (the child's own code, bpy, lives in
blender/population_batch.py). Without Blender (or a batch.py that lacks the option) the
report says so and carries everything else.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

from .view import RENDER_PERCENTILES

RENDER_MODES = 3
SIGMAS = (("m2", -2), ("0", 0), ("p2", 2))
BATCH = Path(__file__).resolve().parents[1] / "batch.py"


def render_names(n_modes=RENDER_MODES, regress=False):
    """The file names batch.py --renders writes, in page order (regress: with --regress)."""
    names = ["mean.png"]
    names += [f"mode{k}_{tag}.png" for k in range(1, n_modes + 1) for tag, _ in SIGMAS]
    names += ["significance.png", "significance_legend.png"]
    return names + (regress_render_names() if regress else [])


def regress_render_names():
    return [f"regress_p{q}.png" for q in RENDER_PERCENTILES]


def blender_command(blender, study_path, column, a, b, test, covariates, alpha, render_dir,
                    regress=None):
    """The headless Blender command line that renders a study's figures, its significance
    map from the same group test as the report's: `test` (the report's GroupTest) gives the
    statistic, relabelings, seed, alignment and shrinkage; covariates (table columns) and
    alpha are the report's."""
    cmd = [blender, "-b", "--python-exit-code", "1", "--python", str(BATCH), "--",
           "--study", str(study_path), "--stats", f"{column}:{a}:{b}", "--statistic", test.test,
           "--n-perm", str(test.n_perm), "--seed", str(test.seed), "--alpha", repr(float(alpha)),
           "--test-procrustes", test.procrustes, "--shrinkage", repr(float(test.shrinkage))]
    if covariates:
        cmd += ["--covariates", ",".join(covariates)]
    if regress:
        cmd += ["--regress", regress]
    return cmd + ["--renders", str(render_dir)]


def blender_env():
    """The environment for a Blender child: this one without the running interpreter's
    folder on PATH. Blender's embedded Python looks for its home along PATH, so launched
    from a pyenv or other non-system Python it took that Python's standard library and lost
    its own site-packages (numpy)."""
    env = dict(os.environ)
    here = os.path.dirname(os.path.realpath(sys.executable))
    keep = [d for d in env.get("PATH", "").split(os.pathsep)
            if d and os.path.realpath(d) != here and Path(d, "python3").resolve().parent != Path(here)]
    env["PATH"] = os.pathsep.join(keep)
    return env


def render(blender, study_path, column, a, b, test, covariates, alpha, render_dir, timeout,
           regress=None):
    """Runs Blender; returns (files found, note or None)."""
    if study_path is None:
        return [], "no renders: the study was given as an object, not a folder Blender can open"
    exe = shutil.which(blender)
    if exe is None:
        return [], f"no renders: Blender ({blender!r}) is not on this machine"
    render_dir.mkdir(parents=True, exist_ok=True)
    for name in render_names(regress=True):  # an earlier run's renders must not pass for this run's
        (render_dir / name).unlink(missing_ok=True)
    cmd = blender_command(exe, study_path, column, a, b, test, covariates, alpha, render_dir, regress)
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=blender_env())
    except subprocess.TimeoutExpired:
        return [], f"no renders: Blender took longer than {timeout} s"
    found = [name for name in render_names(regress=bool(regress)) if (render_dir / name).is_file()]
    if run.returncode != 0:
        tail = "\n".join((run.stdout + run.stderr).strip().splitlines()[-6:])
        return found, (f"Blender failed (exit {run.returncode}); if batch.py lacks --study / "
                       f"--stats / --renders, this build has no population renders yet:\n"
                       f"{tail}")
    missing = [name for name in render_names(regress=bool(regress)) if name not in found]
    return found, (f"Blender wrote no {', '.join(missing)}" if missing else None)
