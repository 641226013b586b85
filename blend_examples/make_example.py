"""The bundled example: a template and an individual, generated (no third-party meshes).

Both are star-shaped "creatures": an ellipsoid with Gaussian bumps, r(u) = 1 + sum a_k
exp(-(1 - u.d_k) / w_k), so the radial map u -> surface is a bijection and u is an exact
sphere map, stored as the spharm_sphere attribute unless --no-maps (the demo parameterizes
them again with the core, as it would any mesh). The individual uses another tessellation
(a randomly rotated, coarser icosphere) and differs plainly (see individual_params: head
turned, limbs of other lengths, a hump grown), in a rotated, scaled and shifted pose, so both
object-space alignment and spherical registration have work to do. Landmarks: vertex groups LM_01..LM_08 on the bump tips and the
ends of the long axis.

    blender -b --factory-startup --python-exit-code 1 --python blend_examples/make_example.py \
        -- --output out/example.blend
"""
import argparse
import sys
from pathlib import Path

import numpy as np

ADDON = Path(__file__).resolve().parents[1] / "addon"

# (direction, amplitude, width) of the bumps: a head, four legs and a tail.
BUMPS = [((1.0, 0.0, 0.45), 0.55, 0.05), ((0.45, 0.6, -0.75), 0.45, 0.03),
         ((0.45, -0.6, -0.75), 0.45, 0.03), ((-0.45, 0.6, -0.75), 0.45, 0.03),
         ((-0.45, -0.6, -0.75), 0.45, 0.03), ((-1.0, 0.0, 0.2), 0.35, 0.02)]
AXES = (1.6, 0.8, 0.7)


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rotation(axis, angle):
    """Rodrigues rotation matrix."""
    k = _unit(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def creature(U, bumps, axes, extra=()):
    """Surface points of the creature over sphere points U, and the landmark directions (the
    tips of `bumps` and the ends of the long axis; `extra` bumps carry no landmark)."""
    dirs = _unit([b[0] for b in bumps])
    r = np.ones(len(U))
    for d, a, w in [(d, a, w) for d, (_, a, w) in zip(dirs, bumps)] + [(_unit(d), a, w) for d, a, w in extra]:
        r += a * np.exp(-(1 - U @ d) / w)
    V = U * r[:, None] * np.asarray(axes)
    ends = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    return V, np.vstack([dirs, _unit(ends @ _rotation((0, 1, 0), 0.35).T)])


def individual_params():
    """Plainly another creature: the head turned 40 degrees to the side and raised, the front
    legs 70% longer, the hind legs shorter, the tail half as long, a hump grown on the back, a
    longer and slimmer body; posed (rotated, scaled, shifted) for the registration to undo."""
    head, fl, fr, hl, hr, tail = BUMPS
    turn = _rotation((0, 0, 1), np.radians(40)) @ _rotation((0, 1, 0), np.radians(-15))
    bumps = [(turn @ _unit(head[0]), head[1] * 1.15, head[2]),
             (fl[0], fl[1] * 1.7, fl[2]), (fr[0], fr[1] * 1.7, fr[2]),
             (hl[0], hl[1] * 0.6, hl[2]), (hr[0], hr[1] * 0.6, hr[2]),
             (tail[0], tail[1] * 0.5, tail[2])]
    hump = [((-0.25, 0.0, 1.0), 0.45, 0.06)]
    axes = np.asarray(AXES) * (1.15, 0.85, 0.95)
    pose = 1.2 * _rotation((0.2, 0.1, 1.0), np.radians(25)), np.array([0.3, -0.2, 0.1])
    return bumps, hump, axes, pose


def make_pair(collection=None, template_level=5, individual_level=4, seed=7, radial_maps=True):
    """Create the objects "template" and "individual" in Blender (with their exact radial
    sphere maps if radial_maps); returns them."""
    if str(ADDON) not in sys.path:
        sys.path.insert(0, str(ADDON))
    import spharm_tools.core as sp
    from spharm_tools.blender import api, mesh_io

    rng = np.random.default_rng(seed)
    Ut, Ft = sp.icosphere(template_level)
    Vt, lm_t = creature(Ut, BUMPS, AXES)
    Ui, Fi = sp.icosphere(individual_level)
    Ui = Ui @ _rotation(rng.normal(size=3), rng.uniform(0, np.pi)).T  # another tessellation
    bumps, hump, axes, (M, t) = individual_params()
    Vi, lm_i = creature(Ui, bumps, axes, hump)
    Vi = Vi @ M.T + t
    out = []
    for name, V, F, U, lm in (("template", Vt, Ft, Ut, lm_t), ("individual", Vi, Fi, Ui, lm_i)):
        obj = mesh_io.new_mesh_object(name, V, F, collection)
        if radial_maps:
            api.set_sphere(obj, U)
        for k, d in enumerate(lm):
            obj.vertex_groups.new(name=f"LM_{k + 1:02d}").add([int(np.argmax(U @ d))], 1.0, 'REPLACE')
        out.append(obj)
    out[1].location.x = 4.0  # side by side in the viewport; the vertices carry the pose
    return tuple(out)


def main(argv):
    import bpy

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--output", required=True, help="the .blend file to write")
    p.add_argument("--no-maps", action="store_true", help="do not store the exact radial sphere maps")
    args = p.parse_args(argv)
    bpy.ops.wm.read_homefile(use_empty=True)
    tpl, ind = make_pair(radial_maps=not args.no_maps)
    save_pair(args.output, tpl, ind, "8 landmarks each")


def save_pair(output, tpl, ind, note):
    """Save the open file as `output` and say what the pair is."""
    import bpy

    Path(output).resolve().parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(Path(output).resolve()))
    print(f"example: {tpl.name} ({len(tpl.data.vertices)} vertices), {ind.name} "
          f"({len(ind.data.vertices)} vertices), {note} -> {output}")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
