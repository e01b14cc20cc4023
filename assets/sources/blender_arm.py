"""Writes `assets/blender_arm.glb` with Blender's own glTF exporter (Khronos glTF Blender I/O), the
way a rigged, animated character part reaches a Bevy game: a capped orange tube (the "ArmMesh")
skinned to a two-bone armature ("Arm": "Upper" then "Fore", the elbow 0.8 m up), with smooth
weights across the elbow, one shape key ("Flex", which thickens the forearm) and one looping
two-second animation ("Wave") that swings both bones sideways and flexes the shape key, all
merged into a single glTF animation.

Not run by the tests or CI: the .glb is committed. To write it again (Blender 4.2 as a Python
module, about 520 MB):

    python3 -m venv /tmp/bpy && /tmp/bpy/bin/pip install bpy==4.2.0
    /tmp/bpy/bin/python assets/sources/blender_arm.py

Blender is Z-up; the exporter turns it Y-up (Blender's +Z is glTF's +Y, Blender's -Y is glTF's
+Z, towards the viewer of the tests' cameras). The comments give glTF's frame where they say "up"
or "towards the viewer"; the numbers in the code are Blender's.
"""

import math
import os

import bpy
from mathutils import Quaternion

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "blender_arm.glb")

LENGTH = 1.6  # the whole arm; each bone is half of it
ELBOW = 0.8
RADIUS = 0.08  # 0.16 m across
SIDES = 16
RINGS = 32  # segments along the arm, so the elbow bends smoothly
BLEND = (0.65, 0.95)  # heights over which the weights go from Upper to Fore
FLEX_ABOVE = 0.9  # the shape key moves only the forearm above this height
FLEX_SCALE = 1.5
FPS = 24
FRAMES = 2 * FPS  # two seconds; keys at 0, FRAMES / 2 and FRAMES

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = FPS
scene.frame_start = 0
scene.frame_end = FRAMES

# The armature, straight up: its rest pose is the bind pose the exporter writes.
arm_data = bpy.data.armatures.new("Arm")
arm = bpy.data.objects.new("Arm", arm_data)
scene.collection.objects.link(arm)
bpy.context.view_layer.objects.active = arm
bpy.ops.object.mode_set(mode="EDIT")
upper = arm_data.edit_bones.new("Upper")
upper.head, upper.tail = (0, 0, 0), (0, 0, ELBOW)
fore = arm_data.edit_bones.new("Fore")
fore.head, fore.tail = (0, 0, ELBOW), (0, 0, LENGTH)
fore.parent = upper
fore.use_connect = True
bpy.ops.object.mode_set(mode="OBJECT")

# The tube: rings of SIDES vertices, counter-clockwise seen from above, so the quads below wind
# counter-clockwise seen from outside (glTF's front faces) and the caps face out of the ends.
verts = []
for i in range(RINGS + 1):
    z = LENGTH * i / RINGS
    for j in range(SIDES):
        a = 2 * math.pi * j / SIDES
        verts.append((RADIUS * math.cos(a), RADIUS * math.sin(a), z))


def v(i, j):
    return i * SIDES + j % SIDES


faces = [(v(i, j), v(i, j + 1), v(i + 1, j + 1), v(i + 1, j)) for i in range(RINGS) for j in range(SIDES)]
faces.append(tuple(v(0, j) for j in reversed(range(SIDES))))  # bottom cap, facing down
faces.append(tuple(v(RINGS, j) for j in range(SIDES)))  # top cap, facing up
mesh = bpy.data.meshes.new("ArmMesh")
mesh.from_pydata(verts, [], faces)
mesh.validate()
# Smooth round sides, flat caps: the cap faces are sharp and so are their rim edges, so the
# exporter splits the rim vertices rather than averaging the cap's normal into the sides.
mesh.shade_smooth()
for f in (len(faces) - 2, len(faces) - 1):
    mesh.polygons[f].use_smooth = False
sharp = mesh.attributes.new("sharp_edge", "BOOLEAN", "EDGE")
rim = {0, RINGS}  # ring indices of the two ends
for e in mesh.edges:
    a, b = e.vertices
    sharp.data[e.index].value = a // SIDES == b // SIDES and a // SIDES in rim

mat = bpy.data.materials.new("ArmMaterial")
mat.use_nodes = True
bsdf = mat.node_tree.nodes["Principled BSDF"]
# Blender's colour sockets are linear; this is sRGB (0.9, 0.45, 0.1), a clear orange.
srgb = (0.9, 0.45, 0.1)
bsdf.inputs["Base Color"].default_value = [((c + 0.055) / 1.055) ** 2.4 for c in srgb] + [1.0]
bsdf.inputs["Roughness"].default_value = 0.8
bsdf.inputs["Metallic"].default_value = 0.0
# The tube is closed and its faces point out, so it is single-sided (glTF doubleSided false).
mat.use_backface_culling = True
mesh.materials.append(mat)

obj = bpy.data.objects.new("ArmMesh", mesh)
scene.collection.objects.link(obj)
obj.parent = arm
obj.modifiers.new("Armature", "ARMATURE").object = arm

# Weights by height: pure Upper below the blend, pure Fore above it, linear in between, so the
# elbow bends as a smooth curve instead of folding at one ring.
g_upper = obj.vertex_groups.new(name="Upper")
g_fore = obj.vertex_groups.new(name="Fore")
for vert in mesh.vertices:
    t = min(max((vert.co.z - BLEND[0]) / (BLEND[1] - BLEND[0]), 0.0), 1.0)
    if t < 1.0:
        g_upper.add([vert.index], 1.0 - t, "REPLACE")
    if t > 0.0:
        g_fore.add([vert.index], t, "REPLACE")

# "Flex": the forearm 50% thicker about the arm's axis. The small margin keeps the ring that
# sits exactly at FLEX_ABOVE (and rounding either way of it) in the Basis.
obj.shape_key_add(name="Basis")
flex = obj.shape_key_add(name="Flex", from_mix=False)
for i, vert in enumerate(mesh.vertices):
    x, y, z = vert.co
    if z > FLEX_ABOVE + 1e-4:
        flex.data[i].co = (x * FLEX_SCALE, y * FLEX_SCALE, z)


def key_bone(bone, frame, degrees):
    """Key `bone` turned `degrees` about glTF's +Z (towards the viewer, Blender's -Y).

    A pose bone's rotation is in its own rest frame, so the armature-space turn is conjugated
    by the bone's rest orientation; both bones' rests point the same way, and the parent only
    turns about that same axis, so the child's turn stays about the viewer's axis too.
    """
    rest = arm_data.bones[bone].matrix_local.to_quaternion()
    turn = Quaternion((0.0, -1.0, 0.0), math.radians(degrees))
    pose_bone = arm.pose.bones[bone]
    pose_bone.rotation_mode = "QUATERNION"
    pose_bone.rotation_quaternion = rest.inverted() @ turn @ rest
    pose_bone.keyframe_insert("rotation_quaternion", frame=frame)


# "Wave": out and back over two seconds, the last keys equal to the first so it loops cleanly.
# Negative turns about the viewer's axis swing the arm to the viewer's right.
for frame, upper_deg, fore_deg, flex_value in ((0, 0, 0, 0.0), (FRAMES // 2, -40, -70, 1.0), (FRAMES, 0, 0, 0.0)):
    key_bone("Upper", frame, upper_deg)
    key_bone("Fore", frame, fore_deg)
    flex.value = flex_value
    flex.keyframe_insert("value", frame=frame)

# The bones' keys live in an action on the armature, the shape key's in another on the mesh's
# shape keys. Pushing each onto an NLA track named "Wave", and exporting in NLA_TRACKS mode,
# makes the exporter merge both into one glTF animation named "Wave".
wave = arm.animation_data.action
wave.name = "Wave"
flex_action = mesh.shape_keys.animation_data.action
flex_action.name = "WaveFlex"
for anim_data, action in ((arm.animation_data, wave), (mesh.shape_keys.animation_data, flex_action)):
    track = anim_data.nla_tracks.new()
    track.name = "Wave"
    track.strips.new(action.name, 0, action)
    anim_data.action = None

# Back to the straight arm and a relaxed forearm: the exporter takes the mesh's default morph
# weights from the current frame.
for pose_bone in arm.pose.bones:
    pose_bone.rotation_quaternion = (1, 0, 0, 0)
flex.value = 0.0
scene.frame_set(0)

bpy.ops.export_scene.gltf(
    filepath=os.path.abspath(OUT),
    export_format="GLB",
    export_yup=True,
    export_apply=False,  # applying modifiers would drop the shape key
    export_cameras=False,
    export_lights=False,
    export_skins=True,
    export_def_bones=True,
    export_rest_position_armature=True,
    export_morph=True,
    export_morph_normal=True,
    export_morph_animation=True,
    export_animations=True,
    export_animation_mode="NLA_TRACKS",
    # The bones' translation and scale never change: leave them out rather than write constant
    # two-key channels, so "Wave" holds only the bones' rotations and the morph weights.
    export_optimize_animation_keep_anim_armature=False,
    export_copyright="bevy_traced_gi contributors; the project's licence",
)
print("wrote", os.path.abspath(OUT))
