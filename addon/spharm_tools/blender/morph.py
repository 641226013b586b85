"""Shape-key morph objects and their animation (paper section 5: template -> individual).

One object, a Basis key and one key per stage; the keys are animated one after another over
the frame range, each cross-fading into the next, so frame_start shows the Basis and
frame_end the last key at value 1.
"""
import numpy as np

from . import mesh_io


def stage_frames(frame_start, frame_end, n):
    """n + 1 integer frames splitting [frame_start, frame_end] into n equal stages."""
    return [int(round(f)) for f in np.linspace(frame_start, frame_end, n + 1)]


def build(name, basis, F, keys, frame_start, frame_end, collection=None):
    """A new mesh object with vertices `basis`, a "Basis" shape key and keys [(name, V)],
    keyframed on key_blocks[name].value. Returns the object."""
    obj = mesh_io.new_mesh_object(name, basis, F, collection)
    return add_keys(obj, keys, frame_start, frame_end)


def add_keys(obj, keys, frame_start, frame_end):
    """A "Basis" shape key (obj's vertices) and keys [(name, V)] on obj, keyframed one after
    another over the frames (see the module docstring). Returns obj."""
    obj.shape_key_add(name="Basis", from_mix=False)
    b = stage_frames(frame_start, frame_end, len(keys))
    for k, (key_name, V) in enumerate(keys):
        kb = obj.shape_key_add(name=key_name, from_mix=False)
        kb.data.foreach_set("co", np.asarray(V, dtype=np.float32).ravel())
        kb.slider_min, kb.slider_max = 0.0, 1.0
        frames = {frame_start: 0.0, b[k]: 0.0, b[k + 1]: 1.0}
        if k + 1 < len(keys):  # hand over to the next stage
            frames[b[k + 2]] = 0.0
        for f, v in sorted(frames.items()):
            kb.value = v
            kb.keyframe_insert("value", frame=f)
        kb.value = 0.0
    obj.data.update()
    return obj


def fcurves(id_data):
    """F-curves of the action assigned to id_data (e.g. a mesh's shape-key datablock), in
    Blender 3.x/4.x (Action.fcurves) and 5.x (layered actions: fcurves live in channel bags)."""
    ad = getattr(id_data, "animation_data", None)
    if ad is None or ad.action is None:
        return []
    action = ad.action
    if hasattr(action, "fcurves"):
        return list(action.fcurves)
    from bpy_extras import anim_utils  # only layered actions (Blender 4.4+) need it

    bag = anim_utils.action_get_channelbag_for_slot(action, ad.action_slot)
    return [] if bag is None else list(bag.fcurves)


def key_value_keyframes(obj, key_name):
    """[(frame, value)] keyframes of key_blocks[key_name].value on a morph object."""
    path = f'key_blocks["{key_name}"].value'
    for fc in fcurves(obj.data.shape_keys):
        if fc.data_path == path:
            return [tuple(p.co) for p in fc.keyframe_points]
    return []
