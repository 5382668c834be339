"""Open a popup GLB or OBJ with Blender's own importer and render it from the camera's
position (Cycles on the CPU), as a Blender user would see it.

Usage (Blender ≥ 3.4; Debian: apt install blender):
    blender -b --factory-startup --python tests/tools/blender_render.py -- ROOM.glb|ROOM.obj OUT.png [SIZE]

Prints one ``RESULT`` line per imported mesh (vertices, faces, UV layers, materials,
images with their size and colour space, bounding box in Blender's z-up frame), then
renders a 90° view along glTF's −z (the panorama's centre; Blender's +y after the
importers' y-up → z-up conversion) over a magenta world, so holes show. Not part of CI
(Blender is large); `tests/test_viewer.py` runs three.js there.
"""

import math
import sys

import bpy
from mathutils import Vector

args = sys.argv[sys.argv.index("--") + 1:]
path, out = args[0], args[1]
size = int(args[2]) if len(args) > 2 else 256

bpy.ops.wm.read_factory_settings(use_empty=True)
if path.lower().endswith((".glb", ".gltf")):
    bpy.ops.import_scene.gltf(filepath=path)
else:
    bpy.ops.wm.obj_import(filepath=path)

for o in bpy.context.scene.objects:
    if o.type != "MESH":
        continue
    me = o.data
    mats = [m for m in me.materials if m]
    imgs = [(n.image.name, tuple(n.image.size), n.image.colorspace_settings.name)
            for m in mats if m.use_nodes for n in m.node_tree.nodes
            if n.type == "TEX_IMAGE" and n.image]
    ws = [o.matrix_world @ v.co for v in me.vertices]
    lo = [round(min(v[i] for v in ws), 2) for i in range(3)]
    hi = [round(max(v[i] for v in ws), 2) for i in range(3)]
    print("RESULT", o.name, "vertices", len(me.vertices), "faces", len(me.polygons),
          "uv_layers", len(me.uv_layers), "materials", [m.name for m in mats],
          "images", imgs, "bbox", lo, hi)

scene = bpy.context.scene
cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
scene.collection.objects.link(cam)
scene.camera = cam
cam.data.angle = math.radians(90)
cam.location = (0, 0, 0)
cam.rotation_euler = Vector((0, 1, 0)).to_track_quat("-Z", "Y").to_euler()
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = 8
scene.cycles.use_denoising = False
scene.view_settings.view_transform = "Standard"  # sRGB out, as the photo
scene.render.resolution_x = scene.render.resolution_y = size
scene.world = bpy.data.worlds.new("world")
scene.world.color = (1, 0, 1)
scene.render.filepath = out
bpy.ops.render.render(write_still=True)
print("RESULT rendered", out)
