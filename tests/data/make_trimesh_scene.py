# Writes trimesh-scene.glb with trimesh 5.2.5 (pip install trimesh==5.2.5):
# a glTF file produced by another tool, used by tests/tests/gltf_external.rs.
import numpy as np, trimesh
from trimesh.visual.material import PBRMaterial
scene = trimesh.Scene()
floor = trimesh.creation.box(extents=[4, 0.02, 4])
floor.apply_translation([0, -0.01, 0])
floor.visual = trimesh.visual.TextureVisuals(material=PBRMaterial(baseColorFactor=[0.5, 0.5, 0.5, 1.0], metallicFactor=0.0, roughnessFactor=1.0, doubleSided=True))
light = trimesh.creation.box(extents=[0.5, 0.02, 0.5])
light.apply_translation([0, 1.5, 0])
light.visual = trimesh.visual.TextureVisuals(material=PBRMaterial(baseColorFactor=[0.0, 0.0, 0.0, 1.0], emissiveFactor=[1.0, 0.8, 0.6], metallicFactor=0.0, roughnessFactor=1.0))
ball = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
ball.apply_translation([0.6, 0.3, 0])
ball.visual = trimesh.visual.TextureVisuals(material=PBRMaterial(baseColorFactor=[0.9, 0.9, 0.9, 1.0], metallicFactor=1.0, roughnessFactor=0.0))
scene.add_geometry(floor, 'floor'); scene.add_geometry(light, 'light'); scene.add_geometry(ball, 'ball')
scene.set_camera(angles=[-0.5, 0, 0], distance=4, center=[0, 0.5, 0], resolution=[64, 48], fov=[60, 45])
data = scene.export(file_type='glb')
open("trimesh-scene.glb", "wb").write(data)
print(len(data))
