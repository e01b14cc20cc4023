"""Writes `assets/blender_courtyard.glb` with Blender's own glTF exporter (Khronos glTF Blender
I/O), the way an artist's scene reaches a Bevy game: a tiled floor whose texture is scaled and
offset by a Mapping node (exported as KHR_texture_transform with a repeating sampler), a striped
wall whose texture is rotated and clamped, an emissive sign lit by an emission texture, a leaf
card cut out by its texture's alpha (exported as alphaMode MASK) and a sun.

Not run by the tests or CI: the .glb is committed. To write it again (Blender 4.2 as a Python
module, about 350 MB):

    python3 -m venv /tmp/bpy && /tmp/bpy/bin/pip install bpy==4.2.0
    /tmp/bpy/bin/python assets/sources/blender_courtyard.py

Blender is Z-up; the exporter turns it Y-up (Blender's -Y is glTF's +Z, towards the viewer of
the tests' cameras). The textures are drawn here, texel by texel, and packed into the file.
"""

import math
import os

import bpy

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "blender_courtyard.glb")


def image(name, size, texel):
    """A packed sRGB RGBA8 image, `texel(x, y)` giving sRGB bytes."""
    img = bpy.data.images.new(name, size, size, alpha=True)
    pixels = []
    for y in range(size):
        for x in range(size):
            pixels.extend(c / 255.0 for c in texel(x, y))
    img.pixels = pixels
    img.pack()
    return img


def material(name):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    return mat, nodes, mat.node_tree.links, nodes["Principled BSDF"]


def textured(mat, nodes, links, img, scale=(1, 1), offset=(0, 0), rotation=0.0, extension="REPEAT"):
    """An image texture node read through a Mapping node (what becomes KHR_texture_transform)."""
    coords = nodes.new("ShaderNodeTexCoord")
    mapping = nodes.new("ShaderNodeMapping")
    mapping.inputs["Location"].default_value = (offset[0], offset[1], 0)
    mapping.inputs["Rotation"].default_value = (0, 0, rotation)
    mapping.inputs["Scale"].default_value = (scale[0], scale[1], 1)
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = img
    tex.extension = extension
    links.new(coords.outputs["UV"], mapping.inputs["Vector"])
    links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    return tex


def plane(name, size, location, rotation, mat, scale=(1, 1, 1)):
    bpy.ops.mesh.primitive_plane_add(size=size, location=location, rotation=rotation)
    obj = bpy.context.active_object
    obj.name = name
    obj.scale = scale
    obj.data.materials.append(mat)
    return obj


bpy.ops.wm.read_factory_settings(use_empty=True)

# Floor: 10 m, grey and white tiles, 16 texels each, the texture repeated 5 times (2 m tiles).
tiles = image("tiles", 64, lambda x, y: (230, 230, 230, 255) if (x // 16 + y // 16) % 2 == 0 else (90, 90, 90, 255))
mat, nodes, links, bsdf = material("Tiles")
tex = textured(mat, nodes, links, tiles, scale=(5, 5), offset=(0.25, 0))
links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
bsdf.inputs["Roughness"].default_value = 0.9
plane("Floor", 10, (0, 0, 0), (0, 0, 0), mat)

# Back wall: 10 m × 4 m facing the viewer, red and white stripes turned a quarter, clamped.
stripes = image("stripes", 64, lambda x, y: (200, 30, 30, 255) if (x // 8) % 2 == 0 else (240, 240, 240, 255))
mat, nodes, links, bsdf = material("Stripes")
tex = textured(mat, nodes, links, stripes, rotation=math.pi / 2, offset=(1, 0), extension="EXTEND")
links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
plane("Wall", 1, (0, 3, 2), (math.pi / 2, 0, 0), mat, scale=(10, 4, 1))

# Sign on the wall: a bright ring on black, lit by its emission texture.
def ring(x, y):
    r = math.hypot(x - 31.5, y - 31.5)
    return (255, 220, 120, 255) if 16 <= r <= 26 else (0, 0, 0, 255)

sign = image("sign", 64, ring)
mat, nodes, links, bsdf = material("Sign")
bsdf.inputs["Base Color"].default_value = (0.02, 0.02, 0.02, 1)
tex = textured(mat, nodes, links, sign)
links.new(tex.outputs["Color"], bsdf.inputs["Emission Color"])
bsdf.inputs["Emission Strength"].default_value = 4.0
plane("Sign", 1.5, (0, 2.95, 2.5), (math.pi / 2, 0, 0), mat)

# Leaf card: green leaves (discs) on a transparent card, cut out where alpha rounds to 0.
def leaves(x, y):
    cx, cy = (x % 16) - 7.5, (y % 16) - 7.5
    return (40, 140, 40, 255) if cx * cx + cy * cy < 36 else (40, 140, 40, 0)

leaf = image("leaves", 64, leaves)
mat, nodes, links, bsdf = material("Leaves")
tex = textured(mat, nodes, links, leaf)
links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
cut = nodes.new("ShaderNodeMath")
cut.operation = "ROUND"
links.new(tex.outputs["Alpha"], cut.inputs[0])
links.new(cut.outputs["Value"], bsdf.inputs["Alpha"])
mat.blend_method = "CLIP"
plane("LeafCard", 1, (-2.5, 0.5, 1.25), (math.pi / 2, 0, 0.3), mat, scale=(2.5, 2.5, 1))

# A white box beside it, for the others to light.
mat, nodes, links, bsdf = material("White")
bsdf.inputs["Base Color"].default_value = (0.8, 0.8, 0.8, 1)
bpy.ops.mesh.primitive_cube_add(size=1.5, location=(2.5, 0.5, 0.75), rotation=(0, 0, 0.4))
bpy.context.active_object.name = "Box"
bpy.context.active_object.data.materials.append(mat)

# The sun, low over the viewer's left shoulder.
bpy.ops.object.light_add(type="SUN", rotation=(math.radians(50), 0, math.radians(-30)))
bpy.context.active_object.data.energy = 3.0

bpy.ops.export_scene.gltf(
    filepath=os.path.abspath(OUT),
    export_format="GLB",
    export_image_format="AUTO",
    export_cameras=False,
    export_lights=True,
    export_copyright="bevy_traced_gi contributors; the project's licence",
)
print("wrote", os.path.abspath(OUT))
