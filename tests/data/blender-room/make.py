# Builds the Blender fixture of tests/tests/blender.rs with Blender's own glTF
# exporter, headless:
#
#   OUT=tests/data/blender-room blender -b --factory-startup --python tests/data/blender-room/make.py
#
# A checkered floor (an image texture with closest filtering), a wall with a
# normal map of horizontal ridges, a tinted glass ball, a point light, a spot
# light and a camera; the world is an HDR sky, which glTF cannot carry, saved
# as sky.hdr beside the scene and passed with --environment.
# Written with Blender 3.4 (Debian 12's package).
import bpy, math, os

out = os.environ.get("OUT", ".")
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene


def make_image(name, w, h, fn, fmt="PNG", ext="png", float_buffer=False):
    img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=float_buffer)
    px = []
    for y in range(h):
        for x in range(w):
            px.extend(fn(x, y))
    img.pixels = px
    img.filepath_raw = os.path.join(out, name + "." + ext)
    img.file_format = fmt
    img.save()
    return img


checker = make_image("checker", 16, 16, lambda x, y: (0.9, 0.9, 0.9, 1) if ((x // 2) + (y // 2)) % 2 == 0 else (0.05, 0.1, 0.6, 1))


def ridge(x, y):
    t = math.sin(2 * math.pi * y / 8.0) * 0.6
    n = (0.0, t, 1.0)
    l = math.sqrt(sum(c * c for c in n))
    return (0.5 + 0.5 * n[0] / l, 0.5 + 0.5 * n[1] / l, 0.5 + 0.5 * n[2] / l, 1.0)


ridges = make_image("ridges", 8, 32, ridge)
ridges.colorspace_settings.name = "Non-Color"
# A sky: blue above, a bright sun patch, dark ground (Blender's pixel rows run from the bottom).
sky = make_image(
    "sky", 32, 16,
    lambda x, y: (20.0, 16.0, 10.0, 1) if (10 <= x < 12 and 11 <= y < 13) else ((0.15, 0.25, 0.5, 1) if y >= 8 else (0.03, 0.03, 0.03, 1)),
    fmt="HDR", ext="hdr", float_buffer=True)


def material(name, build):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    build(m, m.node_tree.nodes["Principled BSDF"])
    return m


def floor_mat(m, bsdf):
    tex = m.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = checker
    tex.interpolation = "Closest"
    m.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 1.0


def wall_mat(m, bsdf):
    tex = m.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = ridges
    nm = m.node_tree.nodes.new("ShaderNodeNormalMap")
    m.node_tree.links.new(tex.outputs["Color"], nm.inputs["Color"])
    m.node_tree.links.new(nm.outputs["Normal"], bsdf.inputs["Normal"])
    bsdf.inputs["Base Color"].default_value = (0.8, 0.3, 0.2, 1)
    bsdf.inputs["Roughness"].default_value = 1.0


def glass_mat(m, bsdf):
    bsdf.inputs["Base Color"].default_value = (1.0, 0.6, 0.3, 1)
    bsdf.inputs["Transmission"].default_value = 1.0
    bsdf.inputs["Roughness"].default_value = 0.0
    bsdf.inputs["IOR"].default_value = 1.5


bpy.ops.mesh.primitive_plane_add(size=4, location=(0, 0, 0))
bpy.context.object.name = "floor"
bpy.context.object.data.materials.append(material("floor", floor_mat))
bpy.ops.mesh.primitive_plane_add(size=4, location=(0, 2, 2), rotation=(math.pi / 2, 0, 0))
bpy.context.object.name = "wall"
bpy.context.object.data.materials.append(material("wall", wall_mat))
bpy.ops.mesh.primitive_uv_sphere_add(radius=0.6, location=(0.3, 0.3, 0.6), segments=24, ring_count=12)
bpy.context.object.name = "ball"
bpy.ops.object.shade_smooth()
bpy.context.object.data.materials.append(material("glass", glass_mat))
bpy.ops.object.light_add(type="POINT", location=(-1, -1, 3))
bpy.context.object.name = "lamp"
bpy.context.object.data.energy = 400
bpy.ops.object.light_add(type="SPOT", location=(1.5, -1.5, 3), rotation=(math.radians(35), 0, math.radians(45)))
bpy.context.object.name = "spot"
bpy.context.object.data.energy = 300
bpy.context.object.data.spot_size = math.radians(40)
bpy.ops.object.camera_add(location=(0, -5, 2.5), rotation=(math.radians(70), 0, 0))
bpy.context.object.name = "camera"
scene.camera = bpy.context.object
world = bpy.data.worlds.new("sky")
world.use_nodes = True
env = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
env.image = sky
world.node_tree.links.new(env.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
scene.world = world
bpy.ops.export_scene.gltf(
    filepath=os.path.join(out, "room.gltf"), export_format="GLTF_SEPARATE", export_lights=True, export_cameras=True
)
