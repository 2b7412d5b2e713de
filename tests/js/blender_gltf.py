"""Run inside Blender (blender -b --factory-startup --python THIS -- FILE.glb): import the file
with Blender's own glTF importer and print, on a line starting RESULT, the meshes with their
shape keys and the actions with their frame ranges, as JSON."""

import json
import sys

import numpy as np

np.bool = bool  # Blender 3.4's glTF importer still uses the removed alias

import bpy  # noqa: E402

path = sys.argv[sys.argv.index("--") + 1]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=path)
meshes = {}
for item in bpy.data.objects:
    if item.type == "MESH":
        keys = item.data.shape_keys
        names = [k.name for k in keys.key_blocks[1:]] if keys else []
        meshes[item.name] = {"vertices": len(item.data.vertices), "shape_keys": names}
actions = {a.name: [float(a.frame_range[0]), float(a.frame_range[1])] for a in bpy.data.actions}
print(
    "RESULT"
    + json.dumps({"meshes": meshes, "actions": actions, "fps": bpy.context.scene.render.fps})
)
