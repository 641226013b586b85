"""The README's any-mesh demo pair: Blender's Suzanne, subdivided twice and smooth-shaded
(7958 vertices; like the plain monkey she has 4 holes and 3 parts, so the mesh check refuses
her) as the template and the bundled example's creature (make_example.py,
on icosphere(4)) as the individual, neither with landmarks.

    blender -b --factory-startup --python-exit-code 1 --python blend_examples/suzanne_example.py \
        -- --output out/suzanne.blend

scripts/demo.sh then runs batch.py on it with --proxy auto --register auto --on-template: the
morph's shape keys land on Suzanne's own vertices.
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_example import ADDON, AXES, BUMPS, creature, save_pair  # noqa: E402


def main(argv):
    import bpy

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--output", required=True, help="the .blend file to write")
    args = p.parse_args(argv)
    if str(ADDON) not in sys.path:
        sys.path.insert(0, str(ADDON))
    import spharm_tools.core as sp
    from spharm_tools.blender import mesh_io

    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_monkey_add()
    tpl = bpy.context.active_object
    tpl.name = "Suzanne"
    mod = tpl.modifiers.new("subdivide", 'SUBSURF')
    mod.levels = 2
    bpy.ops.object.modifier_apply(modifier=mod.name)
    bpy.ops.object.shade_smooth()
    U, F = sp.icosphere(4)
    V, _ = creature(U, BUMPS, AXES)
    ind = mesh_io.new_mesh_object("creature", V * 0.8, F)  # smooth-shaded
    ind.location.x = 4.0
    save_pair(args.output, tpl, ind, "no landmarks")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
