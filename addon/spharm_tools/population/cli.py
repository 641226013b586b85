"""The `spharm-tools` console script.

    spharm-tools cohort MANIFEST --out STUDY [--template ID|MESH] [--degree L] [--level K]
                        [--workers N] [--scheduler ADDRESS] [--retry-failed] ...
    spharm-tools report STUDY --out DIR [--column C] [--a A] [--b B] [--statistic S]
                        [--n-perm N] [--covariates AGE,...] [--seed K] [--no-renders]

Exit status: 0 when every subject of the study is done, 1 when any failed (or is pending),
2 for bad input (the message names the manifest row and column).
"""
import argparse
import errno
import logging
import sys

from ..errors import SpharmError
from . import pipeline
from .engine import run_cohort
from .report import make_report


# The permutation maxima are kept (8 bytes each) and their seeds made up front: a bound
# that keeps a mistyped --n-perm from filling memory before the first permutation.
MAX_PERM = 10_000_000


def _count(low, high=None):
    """argparse type: an integer in [low, high], else a usage error (exit 2) saying so."""
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < low or (high is not None and v > high):
            raise argparse.ArgumentTypeError(f"{v} is outside {low}..{high if high else 'any'}")
        return v
    return parse


def _parser():
    d = pipeline.DEFAULTS
    p = argparse.ArgumentParser(prog="spharm-tools", description="spharm-tools: SPHARM cohorts "
                                "and their statistics")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("cohort", help="run a manifest's subjects into a study folder (resumable)")
    c.add_argument("manifest", help="CSV with columns id,mesh[,sphere,landmarks,group,...]")
    c.add_argument("--out", required=True, help="the study folder (created, or resumed)")
    c.add_argument("--template", help="a subject id of the manifest or a mesh file (default: "
                   "the candidate nearest the mean of the FOE-aligned shapes)")
    c.add_argument("--degree", type=int, default=d["degree"], help="SPHARM degree L (default %(default)s)")
    c.add_argument("--level", type=int, default=d["level"], help="sampling icosphere level (default %(default)s)")
    c.add_argument("--workers", type=_count(0), default=None, help="local worker processes (default: one "
                   "per core; 0 runs in this process)")
    c.add_argument("--threads", type=_count(1), default=None, help="native threads per local worker "
                   "(default: cores // workers)")
    c.add_argument("--scheduler", help="tcp://HOST:PORT of an existing dask scheduler")
    c.add_argument("--retry-failed", action="store_true", help="run the failed subjects again")
    c.add_argument("--register", default=d["register"], choices=pipeline.REGISTER,
                   help="alignment to the template (default %(default)s)")
    c.add_argument("--landmark-method", default=d["landmark_method"],
                   help="registration with landmarks (default %(default)s)")
    c.add_argument("--landmark-free", default=d["landmark_free"],
                   help="landmark-free steps joined by + (default: foe+shrec+refine)")
    c.add_argument("--landmark-refine", action=argparse.BooleanOptionalAction, default=d["landmark_refine"],
                   help="end the landmark chain with the refinement, landmarks held (default %(default)s; "
                        "--no-landmark-refine: R-HSTPS alone)")
    c.add_argument("--groupwise", action=argparse.BooleanOptionalAction, default=d["groupwise"],
                   help="then refine against the study's mean until it settles (default %(default)s)")
    c.add_argument("--align-degree", type=int, default=d["align_degree"],
                   help="degrees the landmark-free alignment compares (default %(default)s; the "
                        "stored fits keep --degree)")
    c.add_argument("--param-method", default=d["param_method"], help="parameterize method (default: its own)")
    c.add_argument("--expand-method", default=d["expand_method"], help="expand method (default %(default)s)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    r = sub.add_parser("report", help="the statistics report of a study: plots, Blender renders, "
                       "one HTML page (options left out take report.make_report's defaults)")
    r.add_argument("study")
    r.add_argument("--out", required=True, help="folder for the report")
    r.add_argument("--column", help="the manifest column that holds the groups")
    r.add_argument("--a", help="the first group (default: the column's first value)")
    r.add_argument("--b", help="the second group (default: the column's second value)")
    r.add_argument("--statistic", choices=("hotelling", "normal_t"))
    r.add_argument("--n-perm", type=_count(1, MAX_PERM), help="permutations of the group test "
                   f"(at most {MAX_PERM})")
    r.add_argument("--covariates", help="comma-separated columns regressed out first")
    r.add_argument("--seed", type=_count(0), help="seed of the permutations (an integer >= 0)")
    r.add_argument("--shrinkage", type=float, help="Hotelling's covariance shrinkage (default: "
                   "the study's, 0.1 on registered points; 0: the textbook T^2)")
    r.add_argument("--blender", help="the Blender executable for the renders")
    r.add_argument("--no-renders", dest="renders", action="store_false", default=None,
                   help="plots and page only, no Blender renders")
    return p


REPORT_OPTIONS = ("column", "a", "b", "statistic", "n_perm", "seed", "shrinkage", "blender", "renders")


def _report(args):
    options = {k: getattr(args, k) for k in REPORT_OPTIONS if getattr(args, k) is not None}
    if args.covariates:
        options["covariates"] = tuple(c for c in args.covariates.split(",") if c)
    make_report(args.study, args.out, **options)


def _quiet_dask():
    """Dask's client logs each lost connection with its traceback; the command reports what
    happened and what to do in one message instead. (distributed sets its loggers' levels
    when imported, hence the import first.)"""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return
    for name in ("distributed", "distributed.client", "distributed.comm", "distributed.core"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def main(argv=None):
    args = _parser().parse_args(argv)
    if args.command == "cohort" and (args.workers != 0 or args.scheduler):
        _quiet_dask()
    try:
        if args.command == "report":
            _report(args)
            return 0
        summ = run_cohort(args.manifest, args.out, workers=args.workers, scheduler=args.scheduler,
                          retry_failed=args.retry_failed, threads=args.threads,
                          progress=False if args.no_progress else None,
                          template=args.template, degree=args.degree, level=args.level,
                          register=args.register, landmark_method=args.landmark_method,
                          landmark_free=args.landmark_free, align_degree=args.align_degree,
                          landmark_refine=args.landmark_refine, groupwise=args.groupwise,
                          param_method=args.param_method, expand_method=args.expand_method)
    except SpharmError as e:
        print(f"spharm-tools {args.command}: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a folder that cannot be written (full, read-only, a file)
        why = {errno.ENOSPC: "the disk is full", errno.EROFS: "the filesystem is read-only"}.get(
            e.errno, e.strerror or str(e))
        print(f"spharm-tools {args.command}: cannot write {e.filename or args.out}: {why}", file=sys.stderr)
        return 2
    return 1 if (summ["failed"] or summ["pending"]) else 0
