"""Run by Blender's Python (the `engines` group's bpy), not by pytest: the World of the bake's README.txt
(Environment Texture of blender_latlong.exr, Equirectangular, Linear Rec.709, no Mapping node), a narrow
camera at the origin looking along each stage direction turned into Blender's Z-up as the README says
(+90 degrees about X), rendered with Cycles on the CPU; prints the centre pixel of each view as JSON.

    python blender_views.py LATLONG_EXR OUT_DIR '[[x, y, z], ...]'
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import bpy
from mathutils import Matrix, Vector

SIZE = 33  # odd: one centre pixel
FIELD_OF_VIEW = math.radians(1.0)  # well inside a marker (about 3.4 degrees across)


def world(latlong: Path) -> None:
    tree = bpy.context.scene.world.node_tree
    tree.nodes.clear()
    environment = tree.nodes.new("ShaderNodeTexEnvironment")
    environment.image = bpy.data.images.load(str(latlong))
    environment.image.colorspace_settings.name = "Linear Rec.709"
    environment.projection = "EQUIRECTANGULAR"
    background = tree.nodes.new("ShaderNodeBackground")
    output = tree.nodes.new("ShaderNodeOutputWorld")
    tree.links.new(environment.outputs["Color"], background.inputs["Color"])
    tree.links.new(background.outputs["Background"], output.inputs["Surface"])


def render_settings(scene) -> None:
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 1
    scene.render.use_persistent_data = True
    scene.cycles.use_denoising = False
    scene.render.resolution_x = scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"


def centre_pixel(path: Path) -> list[float]:
    image = bpy.data.images.load(str(path))
    rgba = image.pixels[:]  # rows bottom to top, RGBA floats, linear (EXR)
    start = 4 * (SIZE // 2 * SIZE + SIZE // 2)
    bpy.data.images.remove(image)
    return list(rgba[start:start + 3])


def main() -> None:
    latlong, out, directions = Path(sys.argv[1]), Path(sys.argv[2]), json.loads(sys.argv[3])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.world = bpy.data.worlds.new("World")
    world(latlong)
    render_settings(scene)
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.data.angle = FIELD_OF_VIEW
    scene.collection.objects.link(camera)
    scene.camera = camera
    z_up = Matrix.Rotation(math.radians(90.0), 3, "X")  # the README's Y-up -> Z-up
    seen = []
    for index, direction in enumerate(directions):
        camera.rotation_euler = (z_up @ Vector(direction)).to_track_quat("-Z", "Y").to_euler()
        scene.render.filepath = str(out / f"view_{index}.exr")
        bpy.ops.render.render(write_still=True)
        seen.append(centre_pixel(out / f"view_{index}.exr"))
    print("VIEWS " + json.dumps(seen))


main()
