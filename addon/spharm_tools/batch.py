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
    from .population import manifest, pipeline
    from .blender import api, mesh_io, population_batch, storage
    from .blender.render import render_strip, setup_render
else:  # run as a script by blender --python
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import spharm_tools.core as sp
    from spharm_tools import expansion, proxy
    from spharm_tools.population import manifest, pipeline
    from spharm_tools.blender import api, mesh_io, population_batch, storage
    from spharm_tools.blender.render import render_strip, setup_render

import bpy
import numpy as np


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


class Failed(Exception):
    pass


def say(step, text):
    print(f"{step}: {text}", flush=True)


def load_object(spec, sphere_file, landmark_file, prefix, from_blend):
    """The object named spec in the open .blend, or a new object read from the file spec."""
    if from_blend:
        obj = bpy.data.objects.get(spec)
        if obj is None or obj.type != 'MESH':
            raise Failed(f"no mesh object {spec!r} in {bpy.data.filepath}")
    else:
        V, F = sp.load_mesh(spec)
        obj = mesh_io.new_mesh_object(Path(spec).stem, V, F)
    if sphere_file:
        S, _ = sp.load_mesh(sphere_file)
        api.set_sphere(obj, S)
    if landmark_file:
        for name, v in manifest.read_landmarks(landmark_file, prefix).items():
            group = obj.vertex_groups.get(name) or obj.vertex_groups.new(name=name)
            group.add([v], 1.0, 'REPLACE')
    return obj


def progress_printer(step, enabled):
    """When enabled, a callback printing each tenth done (headless has no progress bar)."""
    if not enabled:
        return None
    state = {"next": 0.1}

    def progress(f):
        if f >= state["next"]:
            print(f"{step}: {100 * f:.0f}%", flush=True)
            state["next"] = np.floor(f * 10) / 10 + 0.1
        return True

    return progress


def prepare(obj, args):
    """check, parameterize (unless the object has a map and not --reparameterize), expand:
    one line each."""
    V = len(obj.data.vertices)
    try:
        api.check(obj)
        say("check", f"{obj.name}: closed genus-0 mesh ({V} vertices)")
    except sp.MeshError as e:
        if args.proxy == "never":
            raise
        say("check", f"{obj.name}: {e}: mapped through a genus-0 proxy (--proxy {args.proxy})")
    if args.reparameterize or storage.load_sphere(obj.data) is None:
        S, q = api.parameterize(obj, args.param_method,
                                progress=progress_printer("parameterize", args.progress),
                                proxy=args.proxy, resolution=args.proxy_resolution)
        say("parameterize", f"{obj.name}: flipped {q.get('flipped')}, ADC avg {q.get('adc_avg', 0):.4g}")
        r = storage.load_dict(obj.data, storage.PROXY)
        if r:
            say("proxy", f"{obj.name}: {r['reason']}; proxy of {r['vertices']} vertices, "
                         f"{r['holes_closed']} holes closed, {r['parts_joined']} parts joined, "
                         f"{r['handles_cut']} handles cut, distance mean {r['distance_mean']:.3g} "
                         f"max {r['distance_max']:.3g}, {r['transfer_folded']} faces folded")
    else:
        q = storage.load_dict(obj.data, storage.QUALITY)
        say("parameterize", f"{obj.name}: stored sphere map (flipped {q.get('flipped')}, "
                            f"ADC avg {q.get('adc_avg', float('nan')):.4g})")
    C = api.expand(obj, args.degree, args.expand_method,
                   progress=progress_printer("expand", args.progress))
    R = sp.reconstruct(C, storage.load_sphere(obj.data))
    Em, Ea = sp.reconstruction_error(api.mesh_io.mesh_arrays(obj)[0], R)
    say("expand", f"{obj.name}: degree {args.degree}, {len(C)} coefficients, E_m {Em:.3g}, E_a {Ea:.3g}")


def register_step(ind, tpl, args):
    if args.register == "none":
        say("register", "skipped (--register none): morph on the unregistered maps")
        return
    # Landmarks are looked up (a pass over each mesh's vertex groups) only for "auto": a named
    # method reads them itself.
    if args.register == "landmark-free" or (args.register == "auto" and not (
            api.landmarks(ind, args.landmark_prefix) and api.landmarks(tpl, args.landmark_prefix))):
        job = api.LandmarkFreeJob(ind, tpl, args.degree, args.expand_method)
        info = job.finish(job.run(progress_printer("register", args.progress)))
        say("register", f"{ind.name} -> {tpl.name} landmark-free ({info['method']}): RMS to the "
                        f"template {info.get('rms_shrec', info.get('rms_foe', float('nan'))):.3g}")
        return
    method = api.DEFAULTS["register"] if args.register == "auto" else args.register
    info = api.register(ind, tpl, method, args.landmark_prefix, degree=args.degree,
                        progress=progress_printer("register", args.progress))
    text = (f"{ind.name} -> {tpl.name} by {method}: {info['landmarks']} landmarks, "
            f"object-space RMS {info['object_landmark_rms']:.3g}")
    if "cost_adc_avg" in info:
        text += (f", landmark error {info['landmark_error_deg']:.2g} deg, ADC avg {info['cost_adc_avg']:.4g}"
                 f" worst {info['cost_adc_worst']:.4g}, LDC avg {info['cost_ldc_avg']:.4g}, "
                 f"flipped {info['cost_flipped']:.0f}")
    say("register", text)


def run(args):
    from_blend = bool(args.blend)
    if from_blend:
        if not Path(args.blend).is_file():
            raise Failed(f"no .blend file at {args.blend}")
        bpy.ops.wm.open_mainfile(filepath=str(Path(args.blend).resolve()))
    else:
        bpy.ops.wm.read_homefile(use_empty=True)
    tpl = load_object(args.template, args.template_sphere, args.template_landmarks,
                      args.landmark_prefix, from_blend)
    ind = load_object(args.individual, args.individual_sphere, args.individual_landmarks,
                      args.landmark_prefix, from_blend)
    say("load", f"template {tpl.name} ({len(tpl.data.vertices)} vertices, "
                f"{len(api.landmarks(tpl, args.landmark_prefix))} landmarks), individual {ind.name} "
                f"({len(ind.data.vertices)} vertices, {len(api.landmarks(ind, args.landmark_prefix))} landmarks)")
    for obj in (tpl, ind):
        prepare(obj, args)
    register_step(ind, tpl, args)
    registered = storage.COEFFS_REGISTERED in ind.data
    scene = bpy.context.scene
    results = bpy.data.collections.new("SPHARM results")
    scene.collection.children.link(results)
    for d in api.int_list(args.lod, "--lod"):
        rec = api.reconstruct(ind, d, args.sampling, args.level, args.n_theta, args.n_phi,
                              registered=registered, collection=results)
        rec.hide_render = True
        say("reconstruct", f"{rec.name}: degree {d}, {len(rec.data.vertices)} vertices")
    stages = api.int_list(args.stages, "--stages")
    m = api.morph(tpl, ind, args.degree, args.sampling, args.level, args.n_theta, args.n_phi,
                  args.frames[0], args.frames[1], stages, collection=results,
                  on_template=args.on_template)
    keys = [k.name for k in m.data.shape_keys.key_blocks[1:]]
    say("morph", f"{m.name}: {len(m.data.vertices)} vertices, shape keys {', '.join(keys)}, "
                 f"frames {args.frames[0]}-{args.frames[1]}" + ("" if registered else " (unregistered)"))
    for obj in (tpl, ind):  # the renders show the morph only
        obj.hide_render = True
    if args.render:
        setup_render(scene, m, args)
    out = Path(args.output).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(out))
    say("save", str(out))
    if args.render:
        frames = api.int_list(args.render_frames, "--render-frames") or list(m["spharm_morph"]["frames"])
        render_strip(scene, frames, Path(args.render).resolve())
        say("render", f"{args.render}: frames {', '.join(map(str, frames))} ({args.engine})")


def main(argv=None):
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if "--study" in argv:  # a population study: blender/population_batch.py
        return population_batch.main(argv)
    args = parse_args(argv)
    try:
        run(args)
    except (Failed, sp.SpharmError, OSError) as e:
        print(f"error: {e}", file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
