"""A population .blend for docs/population_panel.png: a generated 12-subject study (the tests'
StatsStudy: an ellipsoid with random smooth modes, group b with a bump) through
`batch.py --study`, the real statistics layer, then the panel's settings:

    blender -b --factory-startup --python-exit-code 1 --python blend_examples/population_example.py -- OUT.blend
    xvfb-run -a -s "-screen 0 1500x1900x24" blender --enable-event-simulate OUT.blend \
        --python blend_examples/panel_screenshot.py -- --output shot.png --active hippo_study_mean
"""
import sys
from pathlib import Path

import bpy

root = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(root / "addon"), str(root / "tests" / "blender")]
out = Path(sys.argv[sys.argv.index("--") + 1]).resolve()

import spharm_tools  # noqa: E402
from spharm_tools import batch  # noqa: E402
from spharm_tools.blender import population  # noqa: E402
from test_population import StatsStudy  # noqa: E402

spharm_tools.register()
study = StatsStudy(out.parent / "hippo_study", n=12, level=4, bump=1.5, noise=0.005)
population.open_study(study)  # batch.py finds the reader by its folder
if batch.main(["--study", study.path, "--stats", "group:a:b", "--n-perm", "2000",
               "--subjects", "keys", "--output", str(out)]) != 0:
    sys.exit(1)
s = bpy.context.scene.spharm_population
s.study_path, s.group_a, s.group_b, s.n_perm = "//hippo_study/", "a", "b", 2000
bpy.data.objects["hippo_study_mean"]["Mode 2 (sigma)"] = -1.2
bpy.data.objects["hippo_study_population"].hide_render = True  # the screenshot shows the mean
bpy.context.scene.frame_end = 97
for screen in bpy.data.screens:  # Solid mode coloured by the active colour attribute
    for area in screen.areas:
        if area.type == 'VIEW_3D':
            area.spaces.active.shading.color_type = 'VERTEX'
bpy.ops.wm.save_as_mainfile(filepath=str(out))
