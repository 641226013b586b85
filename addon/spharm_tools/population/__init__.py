"""The population layer (issue 10): a cohort of subjects through the pipeline into a study.

    from spharm_tools.population import run_cohort, Study
    run_cohort("cohort.csv", "study", degree=15)       # or: spharm-tools cohort cohort.csv --out study
    st = Study("study"); st.points()                   # (n_done, P, 3) correspondence points

manifest.py: the CSV; pipeline.py: one subject; engine.py: Dask execution; store.py: the
zarr study store and its reader (API in its docstring); cli.py: the console script;
shape_model.py (Procrustes, mean, PCA) and inference.py (the permutation tests; with glm.py,
mixed.py, classify.py, tfce.py): the analyses; streaming.py: the same out of core;
analyses.py: the analyses of a study by name (Analyses, which Study holds and delegates to).
Above the step modules, which it imports directly (core.py, the facade, re-exports this package).
"""
from .engine import run_cohort
from .manifest import read_manifest
from .store import Study

__all__ = ["run_cohort", "Study", "read_manifest"]
