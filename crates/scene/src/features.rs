use crate::texture::{AlphaMode, MaterialTextures};
use crate::{Light, Scene};
use caustic_materials::Material;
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
    /// Names of the glossy materials (rough metal, frosted glass) in use.
    pub glossy_materials: Vec<String>,
    /// Names of the glass materials whose index depends on the wavelength.
    pub dispersive_materials: Vec<String>,
    /// Names of the glass materials whose inside absorbs (Beer-Lambert).
    pub absorbing_materials: Vec<String>,
    /// The file's format extensions, each with whether it was read.
    pub extensions: Vec<(String, bool)>,
    /// The images textures read: name, width, height, and how often each was halved to fit the budget.
    pub images: Vec<(String, u32, u32, u32)>,
    pub texture_bytes: usize,
    /// Names of the materials with a normal map, and with an alpha mask or blend.
    pub normal_mapped: Vec<String>,
    pub alpha_tested: Vec<String>,
    /// The environment light, described.
    pub environment: Option<String>,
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
            let name = &scene.material_names[m as usize];
            // A texture may change the model per texel: every model it can reach counts.
            let mut kinds = vec![*mat];
            if let Some(t) = scene.textures.of(m) {
                kinds.extend(texel_models(mat, t));
                if t.normal.is_some() {
                    f.normal_mapped.push(name.clone());
                }
                if t.alpha != AlphaMode::Opaque {
                    f.alpha_tested.push(name.clone());
                }
            }
            for k in &kinds {
                f.material_kinds.insert(k.kind_name());
                f.has_specular |= k.is_delta();
            }
            if kinds.iter().any(Material::is_glossy) {
                f.glossy_materials.push(name.clone());
            }
            if mat.is_dispersive() {
                f.dispersive_materials.push(scene.material_names[m as usize].clone());
            }
            if mat.absorbs() {
                f.absorbing_materials.push(scene.material_names[m as usize].clone());
            }
            f.has_emissive_surfaces |= mat.is_emissive();
        }
        for l in &scene.lights.lights {
            let (name, delta) = match l {
                Light::Point { .. } => ("point", true),
                Light::Spot { .. } => ("spot", true),
                Light::Directional { .. } => ("directional", true),
                Light::Area { .. } => ("area", false),
                Light::Sphere { .. } => ("sphere", false),
                Light::Environment => ("environment", false),
            };
            f.light_kinds.insert(name);
            f.has_delta_light |= delta;
        }
        f.extensions = scene.extensions.clone();
        f.images = scene.textures.images.iter().map(|i| (i.name.clone(), i.width, i.height, i.reduced)).collect();
        f.texture_bytes = scene.textures.bytes();
        f.environment = scene.lights.environment.as_ref().map(|e| {
            if e.is_constant() {
                format!("constant radiance {:?}", e.radiance[0].to_array())
            } else {
                format!(
                    "{} ({}x{}, strength {}, rotated {} deg; importance-sampled)",
                    e.name,
                    e.width,
                    e.height,
                    e.strength,
                    e.rotation.to_degrees()
                )
            }
        });
        f.camera_aperture = scene.camera.aperture_radius > 0.0;
        f.triangles = scene.triangles.positions.len();
        f.spheres = scene.spheres.len();
        f.lights = scene.lights.lights.len();
        f
    }
}

/// The models a glTF material's textures can turn it into: its parameters at
/// the ends of the ranges the metallic-roughness and transmission textures
/// span (each texture scales its factor by a value in [0, 1]).
fn texel_models(mat: &Material, t: &MaterialTextures) -> Vec<Material> {
    let Some(p) = t.pbr else { return Vec::new() };
    let mut out = Vec::new();
    let metallic: &[f32] = if t.metallic_roughness.is_some() { &[0.0, 1.0] } else { &[1.0] };
    let roughness: &[f32] = if t.metallic_roughness.is_some() { &[0.0, 0.5, 1.0] } else { &[1.0] };
    let transmission: &[f32] = if t.transmission.is_some() { &[0.0, 1.0] } else { &[1.0] };
    for &m in metallic {
        for &r in roughness {
            for &tr in transmission {
                let q = crate::Pbr {
                    metallic: p.metallic * m,
                    roughness: p.roughness * r,
                    transmission: p.transmission * tr,
                    ..p
                };
                out.push(Material { kind: q.kind(), ..*mat });
            }
        }
    }
    out
}

impl SceneFeatures {
    /// Why the scene needs stochastic progressive photon mapping rather
    /// than ppm, one reason per effect; empty when ppm's measurement points,
    /// traced once, are exact: all on diffuse surfaces (mirrors and smooth
    /// glass are followed exactly by the eye pass) and seen through a
    /// pinhole. A glossy lobe or a lens needs a new camera sample every pass,
    /// and so does dispersive glass, which each camera path must cross at a
    /// wavelength of its own.
    /// True when light must be carried by wavelength rather than by RGB
    /// channel: some glass in the scene disperses.
    pub fn needs_spectral(&self) -> bool {
        !self.dispersive_materials.is_empty()
    }

    /// The transport line of `caustic info`.
    pub fn transport_line(&self) -> String {
        if self.dispersive_materials.is_empty() {
            "rgb".to_string()
        } else {
            let names: Vec<String> = self.dispersive_materials.iter().map(|m| format!("`{m}`")).collect();
            format!("spectral (dispersive material {})", names.join(", "))
        }
    }

    pub fn sppm_reasons(&self) -> Vec<String> {
        let mut r: Vec<String> =
            self.glossy_materials.iter().map(|m| format!("glossy material `{m}` -> sppm")).collect();
        r.extend(
            self.dispersive_materials.iter().map(|m| format!("dispersive material `{m}` -> spectral transport, sppm")),
        );
        if self.camera_aperture {
            r.push("camera aperture > 0 -> sppm".into());
        }
        r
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
            if self.has_delta_light {
                "yes (pt cannot render their caustics; photon mapping, bdpt, vcm and mlt can, and only photon mapping and vcm those seen through glass or in a mirror)"
            } else {
                "no"
            }
        )?;
        writeln!(f, "specular:        {}", if self.has_specular { "yes (mirror or glass)" } else { "no" })?;
        if self.glossy_materials.is_empty() {
            writeln!(f, "glossy:          no")?;
        } else {
            writeln!(f, "glossy:          yes ({})", self.glossy_materials.join(", "))?;
        }
        if self.absorbing_materials.is_empty() {
            writeln!(f, "absorbing glass: no")?;
        } else {
            writeln!(f, "absorbing glass: yes ({}, Beer-Lambert inside)", self.absorbing_materials.join(", "))?;
        }
        if !self.extensions.is_empty() {
            let list = |read: bool| {
                let v: Vec<&str> = self.extensions.iter().filter(|e| e.1 == read).map(|e| e.0.as_str()).collect();
                if v.is_empty() {
                    "none".to_string()
                } else {
                    v.join(", ")
                }
            };
            writeln!(f, "extensions:      read: {}; ignored (see the warnings): {}", list(true), list(false))?;
        }
        if self.images.is_empty() {
            writeln!(f, "textures:        none")?;
        } else {
            let list: Vec<String> = self
                .images
                .iter()
                .map(|(name, w, h, reduced)| {
                    let note = if *reduced > 0 { format!(", halved {reduced}x to fit") } else { String::new() };
                    format!("{name} {w}x{h}{note}")
                })
                .collect();
            let b = self.texture_bytes as f64;
            let size = if b < 1e6 { format!("{:.1} kB", b / 1e3) } else { format!("{:.1} MB", b / 1e6) };
            writeln!(f, "textures:        {} images, {size} decoded ({})", self.images.len(), list.join("; "))?;
        }
        if !self.normal_mapped.is_empty() {
            writeln!(f, "normal maps:     {}", self.normal_mapped.join(", "))?;
        }
        if !self.alpha_tested.is_empty() {
            writeln!(f, "alpha cut-outs:  {} (an any-hit test on every ray)", self.alpha_tested.join(", "))?;
        }
        match &self.environment {
            Some(e) => writeln!(f, "environment:     {e}")?,
            None => writeln!(f, "environment:     none (black)")?,
        }
        writeln!(f, "transport:       {}", self.transport_line())?;
        writeln!(f, "camera aperture: {}", if self.camera_aperture { "yes (depth of field)" } else { "no (pinhole)" })?;
        let reasons = self.sppm_reasons();
        if reasons.is_empty() {
            write!(f, "auto integrator: ppm (measurement points only on diffuse surfaces, pinhole camera)")
        } else {
            write!(f, "auto integrator: sppm ({})", reasons.join("; "))
        }
    }
}
