use crate::environment::{Environment, EnvironmentSource};
use crate::light::EmissionMap;
use crate::texture::{AlphaMode, Image, MaterialTextures, TextureRef, Textures, NO_TEXTURE};
use crate::{
    Camera, Coincident, EmitterTriangle, Light, LightSet, Scene, SceneError, SphereShape, Triangles, NO_LIGHT,
};
use caustic_geometry::{Accel, AccelBackend, Mesh, Sphere};
use caustic_materials::{Material, MaterialId, MaterialKind};
use caustic_math::{Rgb, Vec2, Vec3, Vec4};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Decoded texels a scene may hold by default, in bytes (see
/// [`SceneBuilder::set_texture_budget`]).
pub const DEFAULT_TEXTURE_BUDGET: usize = 1 << 30;

/// Collects materials, meshes, lights and a camera from a loader, validates
/// them and builds the [`Scene`]. Every loader goes through it, so every
/// format gets the same checks.
#[derive(Debug)]
pub struct SceneBuilder {
    path: PathBuf,
    materials: Vec<Material>,
    names: Vec<String>,
    by_name: HashMap<String, MaterialId>,
    meshes: Vec<(Mesh, MaterialId, String)>,
    spheres: Vec<(Sphere, MaterialId, String)>,
    lights: Vec<(Light, String)>,
    camera: Option<Camera>,
    warnings: Vec<String>,
    images: Vec<Image>,
    textures: Vec<Option<MaterialTextures>>,
    texture_budget: usize,
    environment: Option<Environment>,
}

/// The default resolution when a scene names none.
pub const DEFAULT_RESOLUTION: (u32, u32) = (512, 512);

fn check_rgb(c: Rgb, what: &str, max: Option<f32>) -> Result<(), String> {
    if !c.is_finite() {
        return Err(format!("{what} {:?} is not a finite number", c.to_array()));
    }
    if c.min_component() < 0.0 {
        return Err(format!("{what} {:?} is negative", c.to_array()));
    }
    if let Some(m) = max {
        if c.max_component() > m {
            return Err(format!("{what} {:?} exceeds {m}: the surface would create energy", c.to_array()));
        }
    }
    Ok(())
}

fn check_material(m: &Material) -> Result<(), String> {
    match m.kind {
        MaterialKind::Diffuse { reflectance } => check_rgb(reflectance, "reflectance", Some(1.0))?,
        MaterialKind::Mirror { reflectance } => check_rgb(reflectance, "reflectance", Some(1.0))?,
        MaterialKind::Dielectric { ior, tint, cauchy_b } => {
            if !ior.is_finite() || ior <= 0.0 {
                return Err(format!("ior {ior} must be a positive finite number"));
            }
            check_rgb(tint, "tint", Some(1.0))?;
            check_dispersion(ior, cauchy_b)?;
        }
        MaterialKind::RoughDielectric { ior, tint, roughness, cauchy_b } => {
            if !ior.is_finite() || ior <= 0.0 {
                return Err(format!("ior {ior} must be a positive finite number"));
            }
            check_rgb(tint, "tint", Some(1.0))?;
            check_roughness(roughness)?;
            check_dispersion(ior, cauchy_b)?;
        }
        MaterialKind::Conductor { eta, k, roughness } => {
            check_rgb(eta, "eta", None)?;
            check_rgb(k, "k", None)?;
            if (eta + k).min_component() <= 0.0 {
                return Err(format!(
                    "eta {:?} and k {:?} are both zero in a channel: the index of refraction must not vanish",
                    eta.to_array(),
                    k.to_array()
                ));
            }
            check_roughness(roughness)?;
        }
    }
    for (sigma, side) in [(m.absorption.back, "absorption"), (m.absorption.front, "absorption in front")] {
        check_rgb(sigma, side, None)?;
        if !sigma.is_black() && !m.is_dielectric() {
            return Err(format!("{side} {:?}: only a dielectric encloses a medium that absorbs", sigma.to_array()));
        }
    }
    check_rgb(m.emission, "emission", None)
}

/// The largest Cauchy coefficient accepted, in square micrometres. The most
/// dispersive transparent solids (rutile, V_d about 10, and the
/// exaggerations that `KHR_materials_dispersion` allows up to a few times
/// that) stay well below it; beyond it the index at 360 nm would exceed
/// that at 830 nm by more than 2, which no glass does.
pub const MAX_CAUCHY_B: f32 = 0.3;

fn check_dispersion(ior: f32, cauchy_b: f32) -> Result<(), String> {
    if !cauchy_b.is_finite() || cauchy_b < 0.0 {
        return Err(format!(
            "Cauchy coefficient {cauchy_b} (from `cauchy_b` or `abbe`) must be a finite number >= 0: \
             glass refracts blue more than red"
        ));
    }
    if cauchy_b > MAX_CAUCHY_B {
        return Err(format!(
            "Cauchy coefficient {cauchy_b} um^2 (Abbe number {:.3}) exceeds {MAX_CAUCHY_B}: no glass disperses so much",
            caustic_materials::abbe_from_cauchy_b(ior, cauchy_b)
        ));
    }
    if cauchy_b > 0.0 && ior <= 1.0 {
        return Err(format!("a dispersive glass needs ior > 1, not {ior}"));
    }
    Ok(())
}

fn check_roughness(roughness: f32) -> Result<(), String> {
    if !(0.0..=1.0).contains(&roughness) {
        return Err(format!("roughness {roughness} must be a number in [0, 1]"));
    }
    Ok(())
}

impl SceneBuilder {
    /// A builder for the scene read from `path` (used in error messages).
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            materials: Vec::new(),
            names: Vec::new(),
            by_name: HashMap::new(),
            meshes: Vec::new(),
            spheres: Vec::new(),
            lights: Vec::new(),
            camera: None,
            warnings: Vec::new(),
            images: Vec::new(),
            textures: Vec::new(),
            texture_budget: DEFAULT_TEXTURE_BUDGET,
            environment: None,
        }
    }

    /// Sets the environment light, replacing one set before.
    pub fn set_environment(&mut self, environment: Environment) {
        self.environment = Some(environment);
    }

    /// Loads the environment that `source` describes (a file relative to the working directory, or a colour).
    pub fn load_environment(&mut self, source: &EnvironmentSource) -> Result<(), SceneError> {
        let env = source.load().map_err(|e| self.error(format!("environment: {e}")))?;
        self.set_environment(env);
        Ok(())
    }

    /// Adds a decoded image and returns its index for [`TextureRef`]s.
    pub fn add_image(&mut self, image: Image) -> u32 {
        self.images.push(image);
        self.images.len() as u32 - 1
    }

    /// The images added so far.
    pub fn images(&self) -> &[Image] {
        &self.images
    }

    /// Bytes of the images added so far.
    pub fn image_bytes(&self) -> usize {
        self.images.iter().map(Image::bytes).sum()
    }

    /// The decoded texels the scene may hold. Past it, the largest images are
    /// halved (with a warning naming them) until the textures fit.
    pub fn set_texture_budget(&mut self, bytes: usize) {
        self.texture_budget = bytes;
    }

    /// Gives material `m` its textures, after checking that they refer to
    /// images that exist and that their factors are finite.
    pub fn set_textures(&mut self, m: MaterialId, t: MaterialTextures) -> Result<(), SceneError> {
        let name = self.names.get(m.0 as usize).cloned().unwrap_or_default();
        let refs = [t.base_color, t.metallic_roughness, t.emissive, t.normal, t.transmission];
        for r in refs.iter().flatten() {
            if r.image as usize >= self.images.len() {
                return Err(self.error(format!(
                    "material `{name}`: texture refers to image {} of {}",
                    r.image,
                    self.images.len()
                )));
            }
            if !r.transform.iter().all(|v| v.is_finite()) {
                return Err(self.error(format!("material `{name}`: texture transform {:?} is not finite", r.transform)));
            }
        }
        if !t.normal_scale.is_finite() || !(0.0..=1.0).contains(&t.alpha_factor) {
            return Err(self.error(format!(
                "material `{name}`: normal scale {} must be finite and alpha {} in [0, 1]",
                t.normal_scale, t.alpha_factor
            )));
        }
        if let AlphaMode::Mask { cutoff } = t.alpha {
            if !cutoff.is_finite() {
                return Err(self.error(format!("material `{name}`: alphaCutoff {cutoff} is not a finite number")));
            }
        }
        if self.textures.len() <= m.0 as usize {
            self.textures.resize(m.0 as usize + 1, None);
        }
        self.textures[m.0 as usize] = Some(t);
        Ok(())
    }

    /// Halves the largest images until the textures fit the budget.
    fn fit_texture_budget(&mut self) {
        let before = self.image_bytes();
        if before <= self.texture_budget {
            return;
        }
        while self.image_bytes() > self.texture_budget {
            let Some((i, _)) =
                self.images.iter().enumerate().filter(|(_, im)| im.texels.len() > 1).max_by_key(|(_, im)| im.bytes())
            else {
                break;
            };
            self.images[i] = self.images[i].halved();
        }
        let reduced: Vec<String> = self
            .images
            .iter()
            .filter(|im| im.reduced > 0)
            .map(|im| format!("{} to {}x{}", im.name, im.width, im.height))
            .collect();
        self.warn(format!(
            "the textures take {:.0} MB decoded, more than the budget of {:.0} MB (`--texture-memory`): reduced {}",
            before as f64 / 1e6,
            self.texture_budget as f64 / 1e6,
            reduced.join(", ")
        ));
    }

    pub(crate) fn error(&self, message: impl Into<String>) -> SceneError {
        SceneError::new(&self.path, message)
    }

    /// Adds a named material after checking its values.
    pub fn add_material(&mut self, name: &str, material: Material) -> Result<MaterialId, SceneError> {
        check_material(&material).map_err(|e| self.error(format!("material `{name}`: {e}")))?;
        let id = MaterialId(self.materials.len() as u32);
        self.materials.push(material);
        self.names.push(name.to_string());
        self.by_name.insert(name.to_string(), id);
        Ok(id)
    }

    /// The material of that name, if any.
    pub fn material(&self, name: &str) -> Option<MaterialId> {
        self.by_name.get(name).copied()
    }

    /// Names of all materials, for error messages.
    pub fn material_names(&self) -> Vec<String> {
        self.names.clone()
    }

    /// Adds a mesh. Triangles with a non-finite corner or zero area are
    /// skipped with a warning; a mesh with an emissive material becomes an
    /// area light. `what` names the mesh in messages.
    pub fn add_mesh(&mut self, mut mesh: Mesh, material: MaterialId, what: &str) -> Result<(), SceneError> {
        if mesh.positions.iter().any(|p| !p.is_finite()) {
            return Err(self.error(format!("{what}: a vertex position is not finite (NaN or infinity)")));
        }
        if mesh.normals.iter().any(|n| !n.is_finite()) {
            mesh.normals.clear();
            self.warn(format!("{what}: non-finite vertex normals ignored; using face normals"));
        }
        check_precision(&mesh).map_err(|e| self.error(format!("{what}: {e}")))?;
        let removed = mesh.remove_degenerate();
        if removed > 0 {
            self.warn(format!("{what}: skipped {removed} degenerate (zero-area or out-of-range) triangles"));
        }
        let duplicates = remove_duplicate_triangles(&mut mesh);
        if duplicates > 0 {
            self.warn(format!(
                "{what}: skipped {duplicates} duplicate triangles (the same corners in the same order as another)"
            ));
        }
        if mesh.indices.is_empty() {
            if self.materials[material.0 as usize].is_emissive() {
                return Err(self
                    .error(format!("{what}: zero-area light: the emissive mesh has no triangle with positive area")));
            }
            self.warn(format!("{what}: no triangles left; skipped"));
            return Ok(());
        }
        self.meshes.push((mesh, material, what.to_string()));
        Ok(())
    }

    /// Adds a spherical light (an analytic sphere emitting `radiance` outward).
    pub fn add_sphere_light(&mut self, center: Vec3, radius: f32, radiance: Rgb, what: &str) -> Result<(), SceneError> {
        if !center.is_finite() || !radius.is_finite() {
            return Err(self.error(format!("{what}: centre and radius must be finite numbers")));
        }
        if radius <= 0.0 {
            return Err(self.error(format!("{what}: zero-area light: radius {radius} must be positive")));
        }
        check_rgb(radiance, "radiance", None).map_err(|e| self.error(format!("{what}: {e}")))?;
        let mut m = Material::new(MaterialKind::Diffuse { reflectance: Rgb::BLACK });
        m.emission = radiance;
        m.two_sided = false;
        let id = self.add_material(&format!("{what} (emitter)"), m)?;
        self.spheres.push((Sphere { center, radius }, id, what.to_string()));
        Ok(())
    }

    /// Adds a point, spot or directional light after checking its values.
    pub fn add_light(&mut self, light: Light, what: &str) -> Result<(), SceneError> {
        let err = |e: String| self.error(format!("{what}: {e}"));
        match light {
            Light::Point { position, intensity } => {
                if !position.is_finite() {
                    return Err(err("position is not finite".into()));
                }
                check_rgb(intensity, "intensity", None).map_err(err)?;
            }
            Light::Spot { position, direction, intensity, cos_inner, cos_outer } => {
                if !position.is_finite() || !direction.is_finite() || direction.length_squared() < 0.99 {
                    return Err(err("position and a unit direction must be finite".into()));
                }
                if !(cos_inner.is_finite() && cos_outer.is_finite()) || cos_outer >= 1.0 || cos_inner < cos_outer {
                    return Err(err("cone angles must satisfy 0 <= inner <= outer and outer > 0".into()));
                }
                check_rgb(intensity, "intensity", None).map_err(err)?;
            }
            Light::Directional { direction, irradiance } => {
                if !direction.is_finite() || direction.length_squared() < 0.99 {
                    return Err(err("direction must be a finite non-zero vector".into()));
                }
                check_rgb(irradiance, "irradiance", None).map_err(err)?;
            }
            Light::Area { .. } | Light::Sphere { .. } | Light::Environment => {
                return Err(err(
                    "area and sphere lights are added as emissive meshes or with add_sphere_light, an environment with set_environment"
                        .into(),
                ));
            }
        }
        self.lights.push((light, what.to_string()));
        Ok(())
    }

    /// Sets the camera, checking that it is well formed.
    pub fn set_camera(&mut self, camera: Camera) -> Result<(), SceneError> {
        let c = &camera;
        if !(c.position.is_finite() && c.forward.is_finite() && c.up.is_finite()) {
            return Err(self.error("camera: position and orientation must be finite"));
        }
        if !(c.fov_y > 0.0 && c.fov_y < std::f32::consts::PI) {
            return Err(
                self.error(format!("camera: field of view {} degrees must be in (0, 180)", c.fov_y.to_degrees()))
            );
        }
        if !(c.aperture_radius.is_finite() && c.aperture_radius >= 0.0) {
            return Err(self.error("camera: aperture must be a non-negative finite number"));
        }
        if !(c.focus_distance.is_finite() && c.focus_distance > 0.0) {
            return Err(self.error("camera: focus distance must be a positive finite number"));
        }
        if c.width == 0 || c.height == 0 || c.width > 65536 || c.height > 65536 {
            return Err(self.error(format!("camera: resolution {}x{} must be between 1 and 65536", c.width, c.height)));
        }
        self.camera = Some(camera);
        Ok(())
    }

    /// True when a camera was set.
    pub fn has_camera(&self) -> bool {
        self.camera.is_some()
    }

    /// Records a warning shown to the user.
    pub fn warn(&mut self, message: impl Into<String>) {
        self.warnings.push(message.into());
    }

    /// Bounds of everything added so far.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut b: Option<(Vec3, Vec3)> = None;
        let mut grow = |lo: Vec3, hi: Vec3| {
            b = Some(match b {
                Some((a, c)) => (a.min(lo), c.max(hi)),
                None => (lo, hi),
            })
        };
        for (m, _, _) in &self.meshes {
            if let Some((lo, hi)) = m.bounds() {
                grow(lo, hi);
            }
        }
        for (s, _, _) in &self.spheres {
            grow(s.center - Vec3::splat(s.radius), s.center + Vec3::splat(s.radius));
        }
        b
    }

    /// A camera that frames the scene's bounds from the front (+z), used
    /// when a file has none.
    pub fn framing_camera(&self, width: u32, height: u32) -> Camera {
        let (lo, hi) = self.bounds().unwrap_or((Vec3::splat(-1.0), Vec3::splat(1.0)));
        let center = 0.5 * (lo + hi);
        let radius = (0.5 * (hi - lo).length()).max(1e-3);
        let fov = 40f32.to_radians();
        let dist = radius / (0.5 * fov).sin() * 1.05;
        Camera::look_at(center + Vec3::new(0.0, 0.0, dist), center, Vec3::Y, fov, width, height)
            .expect("valid framing camera")
    }

    /// Validates everything and builds the scene with its acceleration structure.
    pub fn build(mut self, backend: AccelBackend) -> Result<Scene, SceneError> {
        if self.camera.is_none() {
            let (w, h) = DEFAULT_RESOLUTION;
            self.camera = Some(self.framing_camera(w, h));
            self.warn("no camera in the scene: using one that frames its bounds");
        }
        let camera = self.camera.unwrap();
        let bounds = self.bounds().unwrap_or((Vec3::ZERO, Vec3::ZERO));
        self.fit_texture_budget();
        self.textures.resize(self.materials.len(), None);
        let textures = Arc::new(Textures::new(std::mem::take(&mut self.images), std::mem::take(&mut self.textures)));
        let mut lights =
            LightSet { scene_center: 0.5 * (bounds.0 + bounds.1), textures: textures.clone(), ..Default::default() };
        lights.scene_radius = (0.5 * (bounds.1 - bounds.0).length()).max(1e-6);
        let mut tris = Triangles::default();
        let any_uvs1 = self.meshes.iter().any(|(m, _, _)| !m.uvs1.is_empty());
        let normal_mapped =
            (0..self.materials.len() as u32).any(|m| textures.of(m).is_some_and(|t| t.normal.is_some()));
        let meshes = std::mem::take(&mut self.meshes);
        for (mesh, material, what) in &meshes {
            let mat = &self.materials[material.0 as usize];
            let mat_textures = textures.of(material.0);
            let corner = |set: &[Vec2], i: usize| {
                if set.is_empty() {
                    [Vec2::ZERO; 3]
                } else {
                    mesh.indices[i].map(|j| set[j as usize])
                }
            };
            let light_id = if mat.is_emissive() {
                let first = lights.emitters.len() as u32;
                let mut area = 0.0f64;
                for i in 0..mesh.triangle_count() {
                    let p = mesh.triangle(i);
                    let a = mesh.triangle_area(i);
                    area += a as f64;
                    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize();
                    lights.emitters.push(EmitterTriangle {
                        p,
                        n,
                        area: a,
                        uv: [corner(&mesh.uvs, i), corner(&mesh.uvs1, i)],
                    });
                }
                if !(area > 0.0 && area.is_finite()) {
                    return Err(self.error(format!("{what}: zero-area light")));
                }
                let mut acc = 0.0f64;
                for e in &lights.emitters[first as usize..] {
                    acc += e.area as f64;
                    lights.emitter_cdf.push((acc / area) as f32);
                }
                *lights.emitter_cdf.last_mut().unwrap() = 1.0;
                let count = mesh.triangle_count() as u32;
                let texture = match mat_textures.and_then(|t| t.emissive) {
                    Some(t) => {
                        let emitters = &lights.emitters[first as usize..];
                        let mean = mean_over_triangles(&textures, &t, emitters);
                        lights.emission_maps.push(EmissionMap { texture: t, mean });
                        lights.emission_maps.len() as u32 - 1
                    }
                    None => NO_TEXTURE,
                };
                lights.lights.push(Light::Area { first, count, radiance: mat.emission, area: area as f32, texture });
                lights.lights.len() as u32 - 1
            } else {
                NO_LIGHT
            };
            let tangents = if normal_mapped {
                let wanted = mat_textures.is_some_and(|t| t.normal.is_some());
                corner_tangents(mesh, wanted, what, &mut self.warnings)
            } else {
                Vec::new()
            };
            for i in 0..mesh.triangle_count() {
                let idx = mesh.indices[i];
                tris.positions.push(mesh.triangle(i));
                tris.normals.push(if mesh.normals.is_empty() {
                    [Vec3::ZERO; 3]
                } else {
                    idx.map(|j| mesh.normals[j as usize])
                });
                tris.uvs.push(corner(&mesh.uvs, i));
                if any_uvs1 {
                    tris.uvs1.push(corner(&mesh.uvs1, i));
                }
                if normal_mapped {
                    tris.tangents.push(tangents.get(i).copied().unwrap_or([Vec4::ZERO; 3]));
                }
                tris.material.push(*material);
                tris.light.push(light_id);
            }
        }
        let mut spheres = Vec::new();
        for (s, material, _) in &self.spheres {
            let radiance = self.materials[material.0 as usize].emission;
            lights.lights.push(Light::Sphere { center: s.center, radius: s.radius, radiance });
            spheres.push(SphereShape { sphere: *s, material: *material, light: lights.lights.len() as u32 - 1 });
        }
        for (l, _) in &self.lights {
            lights.lights.push(*l);
        }
        if let Some(env) = self.environment.take() {
            lights.environment = Some(Arc::new(env));
            lights.lights.push(Light::Environment);
        }
        let powers: Vec<f64> = lights.lights.iter().map(|l| lights.power(l)).collect();
        let Some(light_distribution) = caustic_sampling::Distribution1D::new(powers) else {
            return Err(self.error(
                "the scene has no light with positive power: add a light, or an emissive material on a surface",
            ));
        };
        let coincident = Coincident::find(&tris.positions, &tris.material, &mut self.materials, &mut self.names);
        let accel = Accel::build(&tris.positions, &spheres.iter().map(|s| s.sphere).collect::<Vec<_>>(), backend);
        let absorbing = self.materials.iter().any(Material::absorbs);
        let all = || (0..self.materials.len() as u32).filter_map(|m| textures.of(m));
        let textured = all().any(|t| {
            t.base_color.is_some() || t.metallic_roughness.is_some() || t.emissive.is_some() || t.transmission.is_some()
        });
        let alpha_tested = all().any(|t| t.alpha != AlphaMode::Opaque);
        Ok(Scene {
            textures,
            textured,
            normal_mapped,
            alpha_tested,
            absorbing,
            extensions: Vec::new(),
            accel,
            triangles: tris,
            spheres,
            materials: self.materials,
            material_names: self.names,
            lights,
            light_distribution,
            camera,
            bounds,
            coincident,
            warnings: self.warnings,
            source: self.path.display().to_string(),
        })
    }
}

/// The mean of an emissive texture over an area light's triangles, weighted
/// by area, from 64 stratified points per triangle: what the light's power,
/// and so how often it is chosen, is scaled by.
fn mean_over_triangles(textures: &Textures, t: &TextureRef, emitters: &[EmitterTriangle]) -> Rgb {
    const N: u32 = 8;
    let (mut sum, mut area) = (Rgb::BLACK, 0.0f64);
    for e in emitters {
        let mut c = Rgb::BLACK;
        for i in 0..N * N {
            let u = Vec2::new(((i % N) as f32 + 0.5) / N as f32, ((i / N) as f32 + 0.5) / N as f32);
            let b = caustic_sampling::warp::uniform_triangle(u);
            let uv = e.uv.map(|[t0, t1, t2]| t0 * b.x + t1 * b.y + t2 * (1.0 - b.x - b.y));
            let [r, g, bl, _] = textures.lookup(t, uv, true);
            c += Rgb::new(r, g, bl);
        }
        sum += c * (e.area / (N * N) as f32);
        area += e.area as f64;
    }
    sum * (1.0 / area.max(1e-30) as f32)
}

/// Per-corner tangents of a mesh whose material has a normal map (`wanted`):
/// the file's, or MikkTSpace's, which glTF prescribes when a file has none,
/// computed per corner as the standard asks. Empty when not wanted, or when
/// the mesh has no texture coordinates to orient them (with a warning).
fn corner_tangents(mesh: &Mesh, wanted: bool, what: &str, warnings: &mut Vec<String>) -> Vec<[Vec4; 3]> {
    if !wanted {
        return Vec::new();
    }
    if !mesh.tangents.is_empty() {
        return mesh.indices.iter().map(|t| t.map(|j| mesh.tangents[j as usize])).collect();
    }
    if mesh.uvs.is_empty() {
        warnings.push(format!(
            "{what}: its material has a normal map but the mesh has no texture coordinates; the map is ignored"
        ));
        return Vec::new();
    }
    struct Corners<'a> {
        mesh: &'a Mesh,
        out: Vec<[Vec4; 3]>,
    }
    impl bevy_mikktspace::Geometry for Corners<'_> {
        fn num_faces(&self) -> usize {
            self.mesh.indices.len()
        }
        fn num_vertices_of_face(&self, _: usize) -> usize {
            3
        }
        fn position(&self, face: usize, vert: usize) -> [f32; 3] {
            self.mesh.positions[self.mesh.indices[face][vert] as usize].to_array()
        }
        fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
            if self.mesh.normals.is_empty() {
                let [a, b, c] = self.mesh.triangle(face);
                (b - a).cross(c - a).normalize_or_zero().to_array()
            } else {
                self.mesh.normals[self.mesh.indices[face][vert] as usize].to_array()
            }
        }
        fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
            self.mesh.uvs[self.mesh.indices[face][vert] as usize].to_array()
        }
        fn set_tangent_encoded(&mut self, t: [f32; 4], face: usize, vert: usize) {
            self.out[face][vert] = Vec4::from_array(t);
        }
    }
    let mut corners = Corners { mesh, out: vec![[Vec4::ZERO; 3]; mesh.indices.len()] };
    if !bevy_mikktspace::generate_tangents(&mut corners) {
        warnings.push(format!("{what}: no tangents could be generated for its normal map; the map is ignored"));
        return Vec::new();
    }
    corners.out
}

/// The largest vertex coordinate accepted. Far beyond any scene: at 10^15
/// single-precision coordinates are 10^8 apart. Values read from the wrong
/// bytes (a shifted buffer view) have exponents spread over the whole float
/// range, and the BVH of such points is a chain as deep as the mesh is
/// large, which took 5 s to build for 4,000 triangles.
const MAX_COORDINATE: f32 = 1e15;

/// Refuses a mesh that lies so far from the origin for its size that single
/// precision cannot place its vertices: fewer than four representable steps
/// across it. Such a mesh arrives flattened onto a few rounded coordinates
/// (a ball of radius 0.5 moved 10^16 away becomes a flat disk of overlapping
/// triangles), which renders as garbage and makes every face coincide with
/// every other.
fn check_precision(mesh: &Mesh) -> Result<(), String> {
    let Some(&first) = mesh.positions.first() else { return Ok(()) };
    let (lo, hi) = mesh.positions.iter().fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let extent = (hi - lo).max_element();
    let far = lo.abs().max(hi.abs()).max_element();
    if far > MAX_COORDINATE {
        return Err(format!(
            "a vertex lies {far:e} from the origin, beyond the {MAX_COORDINATE:e} Caustic accepts; a coordinate that large is usually data read from the wrong place"
        ));
    }
    // The spacing of f32 values near `far`.
    let step = far * f32::EPSILON;
    if extent > 0.0 && extent < 4.0 * step {
        return Err(format!(
            "it is {extent:e} across but lies {far:e} from the origin, where single-precision coordinates are {step:e} apart; move the scene nearer the origin or use larger units"
        ));
    }
    Ok(())
}

/// Removes every triangle whose corners, in the same cyclic order, are those
/// of an earlier triangle of the mesh, and returns how many it removed.
///
/// A duplicate adds nothing to an image (a ray reports one of the copies),
/// but many copies of one triangle share one centroid, and the BVH builder's
/// nearest-neighbour clustering degrades to quadratic time on them: an OBJ
/// face of 100,000 corners fanned over four vertices took over a minute to
/// build and overflowed a 2 MiB thread stack. Triangles with the same
/// corners in the opposite order are kept: they are the two sides of a
/// shared face, such as two glass blocks touching.
fn remove_duplicate_triangles(mesh: &mut Mesh) -> usize {
    let corner = |i: u32| mesh.positions[i as usize].to_array().map(f32::to_bits);
    let mut seen = std::collections::HashSet::with_capacity(mesh.indices.len());
    let before = mesh.indices.len();
    let keys: Vec<[[u32; 3]; 3]> = mesh
        .indices
        .iter()
        .map(|t| {
            let c = [corner(t[0]), corner(t[1]), corner(t[2])];
            // The rotation that starts at the smallest corner names the
            // triangle whichever corner the file listed first.
            let first = (0..3).min_by_key(|&k| c[k]).unwrap_or(0);
            [c[first], c[(first + 1) % 3], c[(first + 2) % 3]]
        })
        .collect();
    let mut k = keys.iter();
    mesh.indices.retain(|_| k.next().is_some_and(|key| seen.insert(*key)));
    before - mesh.indices.len()
}

#[cfg(test)]
mod tests {
    use super::{check_precision, remove_duplicate_triangles};
    use caustic_geometry::Mesh;
    use caustic_math::Vec3;

    #[test]
    fn duplicates_in_any_rotation_go_and_the_opposite_side_stays() {
        let positions = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::ZERO, Vec3::X];
        // The second and third repeat the first in other rotations (and with
        // other vertex indices of the same positions); the last is the first
        // seen from the other side.
        let indices = vec![[0, 1, 2], [1, 2, 0], [4, 2, 3], [0, 2, 1]];
        let mut mesh = Mesh { positions, indices, ..Default::default() };
        assert_eq!(remove_duplicate_triangles(&mut mesh), 2);
        assert_eq!(mesh.indices, vec![[0, 1, 2], [0, 2, 1]]);
    }

    #[test]
    fn meshes_single_precision_cannot_place_are_refused() {
        let ball = |offset: f32| Mesh {
            positions: vec![
                Vec3::new(offset, 0.0, 0.0),
                Vec3::new(offset + 1.0, 0.0, 0.0),
                Vec3::new(offset, 1.0, 0.0),
            ],
            ..Mesh::default()
        };
        // A unit triangle 10^4 from the origin: f32 steps of 1e-3 there.
        assert!(check_precision(&ball(1e4)).is_ok());
        // 10^7 away the steps are 1 apart: a unit triangle is one step wide.
        let e = check_precision(&ball(1e7)).unwrap_err();
        assert!(e.contains("single-precision coordinates are"), "{e}");
        // Beyond 10^15 any mesh is refused, whatever its size.
        let mut huge = ball(0.0);
        huge.positions[2].y = -2e38;
        assert!(check_precision(&huge).unwrap_err().contains("beyond"));
    }
}
