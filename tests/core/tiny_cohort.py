"""Tiny generated cohorts for the store, probe and cluster tests (seconds per run): smooth
blobs of 162 vertices (icosphere level 2), degree 4 on the level-2 sampling (162 points)."""
import os
import sys
from pathlib import Path

import numpy as np

import spharm_tools.core as sp
from spharm_tools.population import synthetic

ROOT = Path(__file__).resolve().parents[2]
SETTINGS = dict(degree=4, level=2, align_degree=4, template="s00")


def blob(level=2):
    V, F = sp.icosphere(level)
    r = 1 + 0.3 * V[:, 2] ** 2 + 0.15 * V[:, 0] * V[:, 1]
    return V * r[:, None] * np.array([2.0, 1.0, 0.7]), F


def make(folder, n, seed=0):
    """A cohort of n subjects s00.. in folder (manifest.csv, id,mesh,group,age)."""
    V, F = blob()
    return synthetic.make_cohort(V, F, folder, n, amplitude=0.1, seed=seed)


def env(**extra):
    """The environment of a subprocess: this tree's package importable, one native thread."""
    e = dict(os.environ, PYTHONPATH=str(ROOT / "addon"), OMP_NUM_THREADS="1")
    e.update(extra)
    return e


def cli(*args):
    """The console script's command line, run by this Python."""
    return [sys.executable, "-m", "spharm_tools", *map(str, args)]


def cli_settings():
    s = SETTINGS
    return ["--degree", s["degree"], "--level", s["level"], "--align-degree", s["align_degree"],
            "--template", s["template"]]


def same_study(a, b, tol=1e-9):
    """Two studies hold the same subjects with the same points and coefficients (to tol)."""
    assert a.status() == b.status()
    for x, y in ((a.points(), b.points()), (a.coefficients(), b.coefficients())):
        np.testing.assert_allclose(x, y, rtol=tol, atol=tol * np.abs(x).max())
