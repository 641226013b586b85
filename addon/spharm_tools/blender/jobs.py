"""The headless pipeline's job (batch.py is its entry script): load the template and the
individual (objects of a .blend or mesh files), check, parameterize and expand each,
register, reconstruct levels of detail, morph, save and render, one printed line a step."""
from pathlib import Path

import bpy
import numpy as np

from .. import core as sp
from ..population import manifest
from . import api, mesh_io, storage
from .render import render_strip, setup_render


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
