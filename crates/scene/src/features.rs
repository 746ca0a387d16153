use crate::{Light, Scene};
use std::collections::BTreeSet;
use std::fmt;

/// What a scene calls for: the material and light kinds it uses, whether
/// any light is a delta light, and whether the camera has an aperture.
/// Integrators use this to simulate only what a scene needs.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SceneFeatures {
    pub material_kinds: BTreeSet<&'static str>,
    pub light_kinds: BTreeSet<&'static str>,
    pub has_delta_light: bool,
    pub has_emissive_surfaces: bool,
    pub has_specular: bool,
    pub camera_aperture: bool,
    pub triangles: usize,
    pub spheres: usize,
    pub lights: usize,
}

impl SceneFeatures {
    pub fn of(scene: &Scene) -> Self {
        let mut f = SceneFeatures::default();
        let used: BTreeSet<u32> =
            scene.triangles.material.iter().chain(scene.spheres.iter().map(|s| &s.material)).map(|m| m.0).collect();
        for &m in &used {
            let mat = &scene.materials[m as usize];
            f.material_kinds.insert(mat.kind_name());
            f.has_specular |= mat.is_delta();
            f.has_emissive_surfaces |= mat.is_emissive();
        }
        for l in &scene.lights.lights {
            let (name, delta) = match l {
                Light::Point { .. } => ("point", true),
                Light::Spot { .. } => ("spot", true),
                Light::Directional { .. } => ("directional", true),
                Light::Area { .. } => ("area", false),
                Light::Sphere { .. } => ("sphere", false),
            };
            f.light_kinds.insert(name);
            f.has_delta_light |= delta;
        }
        f.camera_aperture = scene.camera.aperture_radius > 0.0;
        f.triangles = scene.triangles.positions.len();
        f.spheres = scene.spheres.len();
        f.lights = scene.lights.lights.len();
        f
    }
}

impl fmt::Display for SceneFeatures {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let join = |s: &BTreeSet<&str>| {
            if s.is_empty() {
                "none".to_string()
            } else {
                s.iter().copied().collect::<Vec<_>>().join(", ")
            }
        };
        writeln!(f, "geometry:        {} triangles, {} analytic spheres", self.triangles, self.spheres)?;
        writeln!(f, "materials:       {}", join(&self.material_kinds))?;
        writeln!(f, "lights:          {} ({})", self.lights, join(&self.light_kinds))?;
        writeln!(
            f,
            "delta lights:    {}",
            if self.has_delta_light { "yes (only photon mapping renders their caustics)" } else { "no" }
        )?;
        writeln!(f, "specular:        {}", if self.has_specular { "yes (mirror or glass)" } else { "no" })?;
        write!(f, "camera aperture: {}", if self.camera_aperture { "yes (depth of field)" } else { "no (pinhole)" })
    }
}
