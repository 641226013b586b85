"""Headless pipeline: check, parameterize, expand, register, morph, save, render.

    blender --background --python-exit-code 1 --python addon/spharm_tools/batch.py -- \
        --blend in.blend --template template --individual individual --degree 12 \
        --output out/morph.blend --render out/morph.png

Template and individual are object names in --blend, or mesh files (PLY/OBJ/OFF/STL...) with
optional --*-sphere files (same vertices on a sphere) and --*-landmarks JSON files
({"LM_01": vertex index, ...}, or {"landmark_vertices": [...]} named <prefix>01, 02, ...).
Prints one line per step; exits 1 on the first failure.
"""
import argparse
import sys
from pathlib import Path

if __package__:
    from . import core as sp, expansion, proxy
    from .population import pipeline
    from .blender import api, jobs, population_batch
else:  # run as a script by blender --python
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import spharm_tools.core as sp
    from spharm_tools import expansion, proxy
    from spharm_tools.population import pipeline
    from spharm_tools.blender import api, jobs, population_batch


def parse_args(argv):
    p = argparse.ArgumentParser(prog="batch.py", description="spharm-tools headless pipeline "
                                "(arguments after blender's `--`)")
    p.add_argument("--blend", help="open this .blend first; template/individual name objects in it")
    p.add_argument("--template", required=True, help="object name (with --blend) or mesh file")
    p.add_argument("--individual", required=True, help="object name (with --blend) or mesh file")
    for who in ("template", "individual"):
        p.add_argument(f"--{who}-sphere", help=f"mesh file: the {who}'s vertices on a sphere "
                       "centred at the origin (any radius)")
        p.add_argument(f"--{who}-landmarks", help=f"JSON file of the {who}'s landmark vertices")
    p.add_argument("--landmark-prefix", default=api.DEFAULT_PREFIX, help="default %(default)s")
    p.add_argument("--param-method", default=None, help="core parameterization method (default: core's)")
    p.add_argument("--proxy", default=api.DEFAULTS["proxy"], choices=proxy.PROXY_MODES,
                   help="map through a genus-0 proxy: auto (meshes that fail the check or are very "
                        "large), always, never (default %(default)s)")
    p.add_argument("--proxy-resolution", type=int, default=None,
                   help="the proxy's voxels along the longest side (default: the core's)")
    p.add_argument("--reparameterize", action="store_true",
                   help="parameterize even objects that already carry a sphere map")
    p.add_argument("--degree", type=int, default=api.DEFAULTS["degree"], help="expansion degree (default %(default)s)")
    p.add_argument("--expand-method", default=api.DEFAULTS["expand_method"], choices=expansion.METHODS)
    p.add_argument("--register", default=api.DEFAULTS["register"],
                   choices=api.REGISTRATION_METHODS + pipeline.REGISTER,
                   help="registration after object-space alignment (default %(default)s)")
    p.add_argument("--on-template", action="store_true",
                   help="write the morph's shape keys on a copy of the template's own mesh "
                        "(default: on the sampling mesh)")
    p.add_argument("--sampling", default=api.DEFAULTS["sampling"], choices=api.SAMPLINGS)
    p.add_argument("--level", type=int, default=api.DEFAULTS["level"], help="icosphere level (default %(default)s)")
    p.add_argument("--n-theta", type=int, default=api.DEFAULTS["n_theta"])
    p.add_argument("--n-phi", type=int, default=api.DEFAULTS["n_phi"])
    p.add_argument("--lod", default="", help="comma-separated degrees: also reconstruct the "
                   "individual at each (level-of-detail objects)")
    p.add_argument("--frames", type=int, nargs=2, default=(1, 60), metavar=("START", "END"))
    p.add_argument("--stages", default="", help="comma-separated intermediate morph degrees")
    p.add_argument("--output", required=True, help=".blend file to write")
    p.add_argument("--render", help="PNG to write: the render frames side by side")
    p.add_argument("--render-frames", default="", help="comma-separated frames (default: start, "
                   "stage ends)")
    p.add_argument("--engine", default="CYCLES", choices=("CYCLES", "WORKBENCH"),
                   help="CYCLES renders without a display; WORKBENCH needs one (xvfb-run)")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples (default %(default)s)")
    p.add_argument("--resolution", type=int, nargs=2, default=(480, 360), metavar=("X", "Y"))
    p.add_argument("--progress", action="store_true", help="print progress of the long steps")
    return p.parse_args(argv)


def main(argv=None):
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if "--study" in argv:  # a population study: blender/population_batch.py
        return population_batch.main(argv)
    args = parse_args(argv)
    try:
        jobs.run(args)
    except (jobs.Failed, sp.SpharmError, OSError) as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
