//! glTF 2.0 (`.gltf` with external or data-URI buffers, and `.glb`).
//!
//! The mapping onto Caustic's scene model:
//!
//! - Units are metres; radiometric quantities are per RGB channel.
//! - The default scene (or the first one) is walked depth-first, composing
//!   node transforms; every mesh instance is transformed into world space.
//!   Only `TRIANGLES` primitives are read; `POSITION` is required, `NORMAL`,
//!   `TEXCOORD_0`, `TEXCOORD_1` and `TANGENT` are optional, and missing
//!   indices mean sequential ones.
//! - Materials: `KHR_materials_transmission` > 0 is a dielectric with the
//!   `KHR_materials_ior` IOR (default 1.5) tinted by `baseColorFactor`,
//!   smooth at `roughnessFactor == 0` and rough (GGX) otherwise, absorbing
//!   inside by `KHR_materials_volume`'s `attenuationColor` and
//!   `attenuationDistance` (Beer-Lambert, sigma = -ln(colour) / distance; the
//!   volume is the mesh's own, so `thicknessFactor` is not needed);
//!   otherwise `metallicFactor >= 0.5` is a metal of reflectance
//!   `baseColorFactor`: a perfect mirror at `roughnessFactor == 0`, a rough
//!   conductor otherwise; everything else is Lambertian with albedo
//!   `baseColorFactor`. `emissiveFactor` times
//!   `KHR_materials_emissive_strength` is the radiance emitted by the front
//!   (counter-clockwise) face. `doubleSided` decides whether the back of a
//!   diffuse surface scatters. Textures (`texture.rs`) scale the factors,
//!   and the model is chosen again from them at every texel; alpha MASK
//!   and BLEND cut surfaces away through the any-hit filter.
//! - `KHR_lights_punctual` intensities are photometric (candela, lux) and
//!   divided by 683 lm/W unless [`LightUnits::Raw`] says they are already
//!   radiometric. Lights shine along their node's local -Z; `range` is ignored.
//! - The first perspective camera reachable from the scene becomes the
//!   camera, 512 pixels high with its `aspectRatio` (512x512 without one).

use crate::gltf_check::check_references;
use crate::texture::{decode_image, AlphaMode, Filter, MaterialTextures, Pbr, TextureRef, TextureSampler, Wrap};
use crate::{Camera, Image, Light, LightUnits, LoadOptions, Scene, SceneBuilder, SceneError};
use caustic_geometry::Mesh;
use caustic_materials::{Material, MaterialId, MaterialKind};
use caustic_math::{Mat4, Quat, Rgb, Vec2, Vec3, Vec4};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;
use gltf::{buffer, Document, Semantic};
use std::collections::HashMap;
use std::path::Path;

/// Luminous efficacy used to turn lumens into watts, as the glTF
/// specification's photometric units call for; the writer turns watts back
/// into lumens with the same factor.
pub(crate) const LUMENS_PER_WATT: f32 = 683.0;

/// Image height used when the camera has an aspect ratio.
const IMAGE_HEIGHT: u32 = 512;

/// Node visits allowed while walking the hierarchy. A tree never comes close;
/// the limit stops files whose nodes share children level after level from
/// multiplying into billions of instances.
const MAX_NODE_VISITS: usize = 1 << 20;

/// Elements allowed in an accessor that has no buffer view (all zeros plus
/// sparse substitutions), which would otherwise let a tiny file ask for an
/// arbitrarily large allocation.
const MAX_VIEWLESS_ELEMENTS: usize = 1 << 26;

/// Loads a glTF 2.0 file (`.gltf` or `.glb`).
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
    let err = |m: String| SceneError::new(path, m);
    let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read the file: {e}")))?;
    check_glb_header(&bytes).map_err(err)?;
    let invalid = |e: gltf::Error| {
        let detail = e.to_string();
        err(format!(
            "not a valid glTF 2.0 file: {}. Check that it is a .gltf (JSON) or .glb file written by a glTF 2.0 exporter",
            detail.trim_end_matches(';')
        ))
    };
    // Parsed without the crate's validation, which is not safe on every
    // document (see `gltf_check`), then checked here, then validated.
    let gltf::Gltf { document, blob } = gltf::Gltf::from_slice_without_validation(&bytes).map_err(invalid)?;
    check_references(document.as_json()).map_err(|e| err(format!("not a valid glTF 2.0 file: {e}")))?;
    let mut root = document.into_json();
    // A required extension is one a reader must understand: the ones rendered approximately are taken off the
    // list (the validation would refuse them), with the warning of `check_extensions`; any other is an error.
    let mut kept = Vec::new();
    for name in std::mem::take(&mut root.extensions_required) {
        if APPROXIMATED_EXTENSIONS.iter().any(|(n, _)| *n == name) {
            continue;
        }
        if !READ_EXTENSIONS.contains(&name.as_str()) {
            return Err(err(format!(
                "the file requires the extension {name}, which Caustic cannot read (it reads {})",
                READ_EXTENSIONS.join(", ")
            )));
        }
        kept.push(name);
    }
    root.extensions_required = kept;
    let document = Document::from_json(root).map_err(invalid)?;
    let version = &document.as_json().asset.version;
    if !version.starts_with("2.") && version != "2" {
        return Err(err(format!("glTF version {version} is not supported: only glTF 2.x files can be loaded")));
    }
    let mut b = SceneBuilder::new(path);
    b.set_texture_budget(options.texture_budget());
    let extensions = check_extensions(&document, &mut b);
    let buffers = load_buffers(&document, path, blob).map_err(err)?;

    let instances = walk_scene(&document, &mut b).map_err(err)?;

    let nodes: Vec<gltf::Node> = document.nodes().collect();
    let base = path.parent().unwrap_or(Path::new("."));
    let mut materials = MaterialTable { ids: HashMap::new(), images: HashMap::new(), buffers: &buffers, base };
    let mut meshes: HashMap<usize, Vec<LocalPrimitive>> = HashMap::new();
    for inst in &instances {
        let node = &nodes[inst.node];
        let Some(mesh) = node.mesh() else { continue };
        if node.skin().is_some() && inst.first_visit {
            b.warn(format!("{}: skinning is not supported; the mesh is rendered in its bind pose", node_name(node)));
        }
        let prims = match meshes.entry(mesh.index()) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => e.insert(read_mesh(&mesh, &buffers, &mut b).map_err(err)?),
        };
        for prim in prims.iter() {
            let id = materials.get(&document, prim.material, &mut b)?;
            let mut world_mesh = prim.mesh.clone();
            world_mesh.transform(&inst.world);
            b.add_mesh(world_mesh, id, &format!("{} on {}", prim.what, node_name(node)))?;
        }
    }

    for inst in &instances {
        let node = &nodes[inst.node];
        if let Some(light) = node.light() {
            add_light(&mut b, path, &light, node, &inst.world, options.light_units)?;
        }
    }

    let camera_instance = instances.iter().find_map(|inst| {
        let node = &nodes[inst.node];
        node.camera().map(|c| (c, node, inst.world))
    });
    if let Some((camera, node, world)) = camera_instance {
        let what = format!("camera `{}` on {}", camera.name().unwrap_or("unnamed"), node_name(node));
        match camera.projection() {
            gltf::camera::Projection::Perspective(p) => {
                let cam = perspective_camera(&p, &world).map_err(|m| err(format!("{what}: {m}")))?;
                b.set_camera(cam)?;
            }
            gltf::camera::Projection::Orthographic(_) => {
                b.warn(format!(
                    "{what}: orthographic cameras are not supported; using a perspective camera that frames the scene"
                ));
                let cam = b.framing_camera(IMAGE_HEIGHT, IMAGE_HEIGHT);
                b.set_camera(cam)?;
            }
        }
    }
    if let Some(e) = &options.environment {
        b.load_environment(e)?;
    }
    let mut scene = b.build(options.accel)?;
    scene.extensions = extensions;
    Ok(scene)
}

/// The glTF extensions the loader reads.
const READ_EXTENSIONS: [&str; 7] = [
    "KHR_lights_punctual",
    "KHR_texture_transform",
    "KHR_materials_transmission",
    "KHR_materials_ior",
    "KHR_materials_emissive_strength",
    "KHR_materials_volume",
    "KHR_materials_dispersion",
];

/// Extensions the loader knows but does not render, and what it renders instead.
const APPROXIMATED_EXTENSIONS: [(&str, &str); 8] = [
    ("KHR_materials_specular", "specularFactor and specularColorFactor are ignored: glass reflects by the Fresnel law of its index, and diffuse surfaces have no specular layer"),
    ("KHR_materials_clearcoat", "the clear coat is ignored: the base material is rendered alone"),
    ("KHR_materials_sheen", "the sheen is ignored: the base material is rendered alone"),
    ("KHR_materials_iridescence", "the iridescence is ignored: the base material is rendered alone"),
    ("KHR_materials_anisotropy", "the anisotropy is ignored: rough materials are isotropic at their roughnessFactor"),
    ("KHR_materials_unlit", "unlit materials are rendered as lit diffuse surfaces of their baseColorFactor"),
    ("KHR_materials_variants", "each primitive's default material is used"),
    ("KHR_materials_pbrSpecularGlossiness", "the specular-glossiness parameters are ignored: the metallic-roughness ones (or their defaults) are used"),
];

/// Reports, once per file, every extension the file uses: read, approximated (a warning saying what is rendered
/// instead) or unknown (a warning). Returns each extension's name and whether it was read. (A required extension
/// the loader cannot render even approximately was refused before.)
fn check_extensions(document: &Document, b: &mut SceneBuilder) -> Vec<(String, bool)> {
    let mut out = Vec::new();
    for name in document.extensions_used() {
        let read = READ_EXTENSIONS.contains(&name);
        out.push((name.to_string(), read));
        if read {
            continue;
        }
        match APPROXIMATED_EXTENSIONS.iter().find(|(n, _)| *n == name) {
            Some((_, what)) => b.warn(format!("extension {name}: {what}")),
            None => b.warn(format!("extension {name} is not known to Caustic and is ignored")),
        }
    }
    out
}

/// Rejects GLB headers the parser cannot handle safely: it subtracts the
/// header size from the declared length without checking it first.
fn check_glb_header(bytes: &[u8]) -> Result<(), String> {
    if !bytes.starts_with(b"glTF") {
        return Ok(());
    }
    let Some(len) = bytes.get(8..12) else {
        return Err(format!("truncated binary glTF (.glb): the 12-byte header is cut off after {} bytes", bytes.len()));
    };
    let declared = u32::from_le_bytes([len[0], len[1], len[2], len[3]]) as usize;
    if declared < 12 {
        return Err(format!(
            "broken binary glTF (.glb): the header declares a total length of {declared} bytes, less than the header itself"
        ));
    }
    if declared > bytes.len() {
        return Err(format!(
            "truncated binary glTF (.glb): the header declares {declared} bytes but the file has {}",
            bytes.len()
        ));
    }
    Ok(())
}

/// Reads every buffer: the GLB's BIN chunk, data URIs or files next to the
/// glTF. Images are decoded later, when a material uses them.
fn load_buffers(document: &Document, path: &Path, mut blob: Option<Vec<u8>>) -> Result<Vec<buffer::Data>, String> {
    let base = path.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    for buf in document.buffers() {
        let what = match buf.source() {
            buffer::Source::Bin => format!("buffer {} (the .glb BIN chunk)", buf.index()),
            buffer::Source::Uri(uri) if uri.starts_with("data:") => format!("buffer {} (a data URI)", buf.index()),
            buffer::Source::Uri(uri) => {
                // The glTF reader percent-decodes relative URIs and cannot cope
                // with a result that is not UTF-8, so such URIs are refused here.
                if !uri.contains(':') && !percent_decodes_to_utf8(uri) {
                    return Err(format!(
                        "buffer {}: the URI `{uri}` percent-decodes to bytes that are not UTF-8; rename the file",
                        buf.index()
                    ));
                }
                format!("buffer {} (`{uri}`)", buf.index())
            }
        };
        let data = buffer::Data::from_source_and_blob(buf.source(), Some(base), &mut blob).map_err(|e| {
            let hint = match buf.source() {
                buffer::Source::Bin => "the .glb file has no BIN chunk, or several buffers claim it",
                buffer::Source::Uri(uri) if uri.starts_with("data:") => "the data URI is not valid base64",
                buffer::Source::Uri(uri) if uri.contains(':') && !uri.starts_with("file:") => {
                    "only relative paths, file: and data: URIs are supported"
                }
                buffer::Source::Uri(_) => "check that the file exists next to the glTF and is readable",
            };
            format!("{what}: cannot load: {e} ({hint})")
        })?;
        if data.len() < buf.length() {
            return Err(format!(
                "{what}: holds {} bytes but its byteLength says {}; the file is truncated or the wrong one",
                data.len(),
                buf.length()
            ));
        }
        out.push(data);
    }
    Ok(out)
}

/// True when percent-decoding `uri` gives valid UTF-8.
fn percent_decodes_to_utf8(uri: &str) -> bool {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            if let (Some(h), Some(l)) = (hex(bytes[i + 1]), hex(bytes[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8(out).is_ok()
}

/// One visit of a node while walking the scene, with its world transform.
struct Instance {
    node: usize,
    world: Mat4,
    /// False when the node was reached again through another parent.
    first_visit: bool,
}

/// The nodes of the default scene (or the first scene) in depth-first
/// pre-order, with composed world transforms.
fn walk_scene(document: &Document, b: &mut SceneBuilder) -> Result<Vec<Instance>, String> {
    let node_count = document.nodes().len();
    let roots: Vec<usize> = match document.default_scene().or_else(|| document.scenes().next()) {
        Some(scene) => scene.nodes().map(|n| n.index()).collect(),
        None => {
            let mut is_child = vec![false; node_count];
            for n in document.nodes() {
                for c in n.children() {
                    if let Some(flag) = is_child.get_mut(c.index()) {
                        *flag = true;
                    }
                }
            }
            let roots: Vec<usize> = (0..node_count).filter(|&i| !is_child[i]).collect();
            if !roots.is_empty() {
                b.warn("the file defines no scene: rendering every node that has no parent");
            }
            roots
        }
    };
    let nodes: Vec<gltf::Node> = document.nodes().collect();

    enum Step {
        Enter(usize, Mat4),
        Exit(usize),
    }
    let mut stack: Vec<Step> = roots.iter().rev().map(|&i| Step::Enter(i, Mat4::IDENTITY)).collect();
    let mut on_path = vec![false; node_count];
    let mut visited = vec![false; node_count];
    let mut out = Vec::new();
    while let Some(step) = stack.pop() {
        let (index, parent) = match step {
            Step::Exit(i) => {
                on_path[i] = false;
                continue;
            }
            Step::Enter(i, parent) => (i, parent),
        };
        let node = nodes.get(index).ok_or_else(|| format!("the scene refers to node {index}, which does not exist"))?;
        if on_path[index] {
            return Err(format!(
                "{} is its own ancestor: the node hierarchy has a cycle, which glTF forbids",
                node_name(node)
            ));
        }
        if out.len() >= MAX_NODE_VISITS {
            return Err(format!(
                "the node hierarchy expands to more than {MAX_NODE_VISITS} node instances; nodes must form a tree"
            ));
        }
        let world = parent * local_transform(node)?;
        if !world.is_finite() {
            return Err(format!("{}: its world transform is not finite (NaN or infinity)", node_name(node)));
        }
        out.push(Instance { node: index, world, first_visit: !visited[index] });
        visited[index] = true;
        on_path[index] = true;
        stack.push(Step::Exit(index));
        let children: Vec<usize> = node.children().map(|c| c.index()).collect();
        for &c in children.iter().rev() {
            stack.push(Step::Enter(c, world));
        }
    }
    Ok(out)
}

/// A node's transform relative to its parent: its matrix, or translation *
/// rotation * scale.
fn local_transform(node: &gltf::Node) -> Result<Mat4, String> {
    match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => Ok(Mat4::from_cols_array_2d(&matrix)),
        gltf::scene::Transform::Decomposed { translation, rotation, scale } => {
            // Exporters sometimes write slightly denormalised quaternions;
            // normalising keeps the rotation from also scaling.
            let q = Quat::from_array(rotation);
            let q = if q.is_finite() && q.length_squared() > 0.0 {
                q.normalize()
            } else {
                return Err(format!("{}: rotation {rotation:?} is not a usable quaternion", node_name(node)));
            };
            Ok(Mat4::from_scale_rotation_translation(scale.into(), q, translation.into()))
        }
    }
}

fn node_name(node: &gltf::Node) -> String {
    match node.name() {
        Some(n) => format!("node `{n}`"),
        None => format!("node {}", node.index()),
    }
}

/// A primitive read once per glTF mesh, in the mesh's local space.
struct LocalPrimitive {
    mesh: Mesh,
    material: Option<usize>,
    what: String,
}

/// Reads the triangle primitives of a mesh; other modes are skipped with a
/// warning.
fn read_mesh(mesh: &gltf::Mesh, buffers: &[buffer::Data], b: &mut SceneBuilder) -> Result<Vec<LocalPrimitive>, String> {
    let mesh_name = match mesh.name() {
        Some(n) => format!("mesh `{n}`"),
        None => format!("mesh {}", mesh.index()),
    };
    let mut out = Vec::new();
    for prim in mesh.primitives() {
        let what = format!("{mesh_name} primitive {}", prim.index());
        if prim.mode() != Mode::Triangles {
            b.warn(format!("{what}: mode {:?} is not supported (only TRIANGLES); skipped", prim.mode()));
            continue;
        }
        let attr = |s: Semantic| prim.get(&s);
        let Some(pos_acc) = attr(Semantic::Positions) else {
            return Err(format!("{what}: has no POSITION attribute"));
        };
        let positions: Vec<Vec3> = read_floats(&pos_acc, buffers, 3)
            .map_err(|e| format!("{what}: POSITION {e}"))?
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect();
        let mut normals = Vec::new();
        if let Some(acc) = attr(Semantic::Normals) {
            normals = read_floats(&acc, buffers, 3)
                .map_err(|e| format!("{what}: NORMAL {e}"))?
                .chunks_exact(3)
                .map(|c| Vec3::new(c[0], c[1], c[2]))
                .collect();
            if normals.len() != positions.len() {
                b.warn(format!("{what}: {} normals for {} positions; normals ignored", normals.len(), positions.len()));
                normals.clear();
            }
        }
        // Texture coordinates of set `set`, dropped with a warning when there are not one per position.
        let tex_coords = |set: u32, b: &mut SceneBuilder| -> Result<Vec<Vec2>, String> {
            let Some(acc) = attr(Semantic::TexCoords(set)) else { return Ok(Vec::new()) };
            let uvs: Vec<Vec2> = read_floats(&acc, buffers, 2)
                .map_err(|e| format!("{what}: TEXCOORD_{set} {e}"))?
                .chunks_exact(2)
                .map(|c| Vec2::new(c[0], c[1]))
                .collect();
            if uvs.len() != positions.len() {
                b.warn(format!(
                    "{what}: {} texture coordinates (TEXCOORD_{set}) for {} positions; ignored",
                    uvs.len(),
                    positions.len()
                ));
                return Ok(Vec::new());
            }
            Ok(uvs)
        };
        let uvs = tex_coords(0, b)?;
        let uvs1 = tex_coords(1, b)?;
        let mut tangents = Vec::new();
        if let Some(acc) = attr(Semantic::Tangents) {
            tangents = read_floats(&acc, buffers, 4)
                .map_err(|e| format!("{what}: TANGENT {e}"))?
                .chunks_exact(4)
                .map(|c| Vec4::new(c[0], c[1], c[2], c[3]))
                .collect();
            if tangents.len() != positions.len() || tangents.iter().any(|t| !t.is_finite()) {
                b.warn(format!(
                    "{what}: {} TANGENT for {} positions, or not finite; MikkTSpace tangents are used",
                    tangents.len(),
                    positions.len()
                ));
                tangents.clear();
            }
        }
        let flat: Vec<u32> = match prim.indices() {
            Some(acc) => read_indices(&acc, buffers).map_err(|e| format!("{what}: indices {e}"))?,
            None => {
                let n = u32::try_from(positions.len())
                    .map_err(|_| format!("{what}: too many vertices for 32-bit indices"))?;
                (0..n).collect()
            }
        };
        if flat.len() % 3 != 0 {
            b.warn(format!(
                "{what}: {} indices is not a multiple of 3; the trailing {} ignored",
                flat.len(),
                flat.len() % 3
            ));
        }
        let indices = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        if prim.morph_targets().len() > 0 {
            b.warn(format!("{what}: morph targets are not supported; the base shape is used"));
        }
        out.push(LocalPrimitive {
            mesh: Mesh { positions, normals, uvs, uvs1, tangents, indices },
            material: prim.material().index(),
            what,
        });
    }
    Ok(out)
}

/// The bytes of a buffer view.
fn view_bytes<'a>(view: &buffer::View, buffers: &'a [buffer::Data]) -> Result<&'a [u8], String> {
    let data = buffers.get(view.buffer().index()).ok_or_else(|| {
        format!("buffer view {} refers to buffer {}, which does not exist", view.index(), view.buffer().index())
    })?;
    let start = view.offset();
    let range = start.checked_add(view.length()).and_then(|end| data.get(start..end));
    range.ok_or_else(|| {
        format!(
            "buffer view {} (bytes {start}..{}) lies outside buffer {} ({} bytes)",
            view.index(),
            start.saturating_add(view.length()),
            view.buffer().index(),
            data.len()
        )
    })
}

/// Reads an accessor of `n` components per element into a flat vector,
/// decoding each component with `decode` (given its bytes). Every offset is
/// checked, so a file whose accessors point outside their buffers is an error
/// rather than a crash.
fn read_accessor<T: Copy + Default>(
    acc: &gltf::Accessor,
    buffers: &[buffer::Data],
    n: usize,
    decode: impl Fn(&[u8]) -> T,
) -> Result<Vec<T>, String> {
    let id = acc.index();
    let comp = acc.data_type().size();
    let elem = comp * n;
    let count = acc.count();
    if count == 0 {
        return Ok(Vec::new());
    }
    let mut out = match acc.view() {
        Some(view) => {
            let bytes = view_bytes(&view, buffers).map_err(|e| format!("(accessor {id}): {e}"))?;
            let stride = view.stride().unwrap_or(elem);
            if stride < elem {
                return Err(format!(
                    "(accessor {id}): buffer view {} has byteStride {stride}, smaller than one {elem}-byte element",
                    view.index()
                ));
            }
            let start = acc.offset();
            let end =
                (count - 1).checked_mul(stride).and_then(|s| s.checked_add(start)).and_then(|s| s.checked_add(elem));
            match end {
                Some(end) if end <= bytes.len() => {}
                _ => {
                    return Err(format!(
                        "(accessor {id}): {count} elements from byte {start} with stride {stride} do not fit in buffer view {} ({} bytes); the accessor is out of range",
                        view.index(),
                        bytes.len()
                    ))
                }
            }
            let mut out = Vec::with_capacity(count * n);
            for i in 0..count {
                let at = start + i * stride;
                for c in 0..n {
                    out.push(decode(&bytes[at + c * comp..at + (c + 1) * comp]));
                }
            }
            out
        }
        None => {
            if count > MAX_VIEWLESS_ELEMENTS {
                return Err(format!(
                    "(accessor {id}): count {count} is implausibly large for an accessor without data"
                ));
            }
            vec![T::default(); count * n]
        }
    };
    if let Some(sparse) = acc.sparse() {
        let k = sparse.count();
        if k > count {
            return Err(format!("(accessor {id}): {k} sparse substitutions for {count} elements"));
        }
        let idx = sparse.indices();
        let idx_size = idx.index_type().size();
        let idx_bytes =
            view_bytes(&idx.view(), buffers).map_err(|e| format!("(accessor {id}, sparse indices): {e}"))?;
        let val_bytes =
            view_bytes(&sparse.values().view(), buffers).map_err(|e| format!("(accessor {id}, sparse values): {e}"))?;
        let idx_start = idx.offset();
        let val_start = sparse.values().offset();
        let fits = |start: usize, size: usize, len: usize| {
            k.checked_mul(size).and_then(|s| s.checked_add(start)).is_some_and(|end| end <= len)
        };
        if !fits(idx_start, idx_size, idx_bytes.len()) || !fits(val_start, elem, val_bytes.len()) {
            return Err(format!("(accessor {id}): the sparse indices or values lie outside their buffer views"));
        }
        for j in 0..k {
            let at = idx_start + j * idx_size;
            let target = match idx_size {
                1 => idx_bytes[at] as usize,
                2 => u16::from_le_bytes([idx_bytes[at], idx_bytes[at + 1]]) as usize,
                _ => u32::from_le_bytes([idx_bytes[at], idx_bytes[at + 1], idx_bytes[at + 2], idx_bytes[at + 3]])
                    as usize,
            };
            if target >= count {
                return Err(format!("(accessor {id}): sparse index {target} is out of range for {count} elements"));
            }
            for c in 0..n {
                let v = val_start + j * elem + c * comp;
                out[target * n + c] = decode(&val_bytes[v..v + comp]);
            }
        }
    }
    Ok(out)
}

fn dims_name(d: Dimensions) -> &'static str {
    match d {
        Dimensions::Scalar => "SCALAR",
        Dimensions::Vec2 => "VEC2",
        Dimensions::Vec3 => "VEC3",
        Dimensions::Vec4 => "VEC4",
        Dimensions::Mat2 => "MAT2",
        Dimensions::Mat3 => "MAT3",
        Dimensions::Mat4 => "MAT4",
    }
}

/// Reads a float attribute of `n` components; integer data is converted,
/// normalised to [0, 1] or [-1, 1] when the accessor says so.
fn read_floats(acc: &gltf::Accessor, buffers: &[buffer::Data], n: usize) -> Result<Vec<f32>, String> {
    if acc.dimensions().multiplicity() != n {
        return Err(format!(
            "(accessor {}): has type {}, expected {}",
            acc.index(),
            dims_name(acc.dimensions()),
            dims_name(match n {
                2 => Dimensions::Vec2,
                _ => Dimensions::Vec3,
            })
        ));
    }
    let norm = acc.normalized();
    let dt = acc.data_type();
    read_accessor(acc, buffers, n, |s| match dt {
        DataType::F32 => f32::from_le_bytes([s[0], s[1], s[2], s[3]]),
        DataType::U8 if norm => s[0] as f32 / 255.0,
        DataType::U8 => s[0] as f32,
        DataType::I8 if norm => (s[0] as i8 as f32 / 127.0).max(-1.0),
        DataType::I8 => s[0] as i8 as f32,
        DataType::U16 if norm => u16::from_le_bytes([s[0], s[1]]) as f32 / 65535.0,
        DataType::U16 => u16::from_le_bytes([s[0], s[1]]) as f32,
        DataType::I16 if norm => (i16::from_le_bytes([s[0], s[1]]) as f32 / 32767.0).max(-1.0),
        DataType::I16 => i16::from_le_bytes([s[0], s[1]]) as f32,
        DataType::U32 => u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as f32,
    })
}

/// Reads an index accessor: unsigned bytes, shorts or ints.
fn read_indices(acc: &gltf::Accessor, buffers: &[buffer::Data]) -> Result<Vec<u32>, String> {
    if acc.dimensions() != Dimensions::Scalar {
        return Err(format!("(accessor {}): has type {}, expected SCALAR", acc.index(), dims_name(acc.dimensions())));
    }
    let dt = acc.data_type();
    if !matches!(dt, DataType::U8 | DataType::U16 | DataType::U32) {
        return Err(format!(
            "(accessor {}): component type {dt:?} is not allowed; indices must be unsigned bytes, shorts or ints",
            acc.index()
        ));
    }
    read_accessor(acc, buffers, 1, |s| match dt {
        DataType::U8 => s[0] as u32,
        DataType::U16 => u16::from_le_bytes([s[0], s[1]]) as u32,
        _ => u32::from_le_bytes([s[0], s[1], s[2], s[3]]),
    })
}

/// A texture slot of a material: the texture, its coordinate set and its `KHR_texture_transform`.
type Slot<'d> = (gltf::texture::Texture<'d>, u32, Option<serde_json::Value>);

/// Scene materials made from glTF materials on first use; `None` is the
/// glTF default material of primitives that name none. Images are decoded
/// on first use too, once however many textures share them.
struct MaterialTable<'a> {
    ids: HashMap<Option<usize>, MaterialId>,
    images: HashMap<usize, u32>,
    buffers: &'a [buffer::Data],
    base: &'a Path,
}

impl MaterialTable<'_> {
    fn get(
        &mut self,
        document: &Document,
        index: Option<usize>,
        b: &mut SceneBuilder,
    ) -> Result<MaterialId, SceneError> {
        if let Some(&id) = self.ids.get(&index) {
            return Ok(id);
        }
        let id = match index.and_then(|i| document.materials().nth(i)) {
            Some(m) => {
                let name = m.name().map_or_else(|| format!("material {}", index.unwrap_or(0)), str::to_string);
                let material = convert_material(&m, &name, b)?;
                let textures = self.textures(&m, &name, &material, b)?;
                let id = b.add_material(&name, material)?;
                if let Some(t) = textures {
                    b.set_textures(id, t)?;
                }
                id
            }
            None => {
                // The glTF default: white, metallic 1, roughness 1 and single
                // sided, which the rule above makes a white Lambertian.
                let m = Material {
                    kind: MaterialKind::Diffuse { reflectance: Rgb::WHITE },
                    emission: Rgb::BLACK,
                    two_sided: false,
                    absorption: caustic_materials::Absorption::NONE,
                };
                b.add_material("glTF default material", m)?
            }
        };
        self.ids.insert(index, id);
        Ok(id)
    }

    /// The textures of glTF material `m` and its alpha mode, or `None` when
    /// it has neither.
    fn textures(
        &mut self,
        m: &gltf::Material,
        name: &str,
        material: &Material,
        b: &mut SceneBuilder,
    ) -> Result<Option<MaterialTextures>, SceneError> {
        let what = format!("material `{name}`");
        let pbr = m.pbr_metallic_roughness();
        let mut t = MaterialTextures {
            normal_scale: 1.0,
            alpha_factor: pbr.base_color_factor()[3].clamp(0.0, 1.0),
            ..Default::default()
        };
        fn info<'d>(i: gltf::texture::Info<'d>) -> Slot<'d> {
            let transform = i.extension_value("KHR_texture_transform").cloned();
            (i.texture(), i.tex_coord(), transform)
        }
        let slots = [
            (pbr.base_color_texture().map(info), "baseColorTexture"),
            (pbr.metallic_roughness_texture().map(info), "metallicRoughnessTexture"),
            (m.emissive_texture().map(info), "emissiveTexture"),
            (m.transmission().and_then(|x| x.transmission_texture()).map(info), "transmissionTexture"),
            (
                m.normal_texture().map(|n| {
                    t.normal_scale = n.scale();
                    let transform = n.extensions().and_then(|e| e.get("KHR_texture_transform")).cloned();
                    (n.texture(), n.tex_coord(), transform)
                }),
                "normalTexture",
            ),
        ];
        let mut refs = [None; 5];
        for (r, (slot, slot_name)) in refs.iter_mut().zip(slots) {
            if let Some((tex, set, transform)) = slot {
                *r = Some(self.texture_ref(&tex, set, transform.as_ref(), &format!("{what} {slot_name}"), b)?);
            }
        }
        [t.base_color, t.metallic_roughness, t.emissive, t.transmission, t.normal] = refs;
        t.alpha = match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Mask => AlphaMode::Mask { cutoff: m.alpha_cutoff().unwrap_or(0.5) },
            gltf::material::AlphaMode::Blend => AlphaMode::Blend,
        };
        // Blending a surface that is opaque everywhere changes nothing, and would cost every ray an any-hit test.
        if t.alpha == AlphaMode::Blend && t.base_color.is_none() && t.alpha_factor >= 1.0 {
            t.alpha = AlphaMode::Opaque;
        }
        let textured = t.base_color.is_some() || t.metallic_roughness.is_some() || t.transmission.is_some();
        if textured {
            let transmission = m.transmission().map_or(0.0, |x| x.transmission_factor());
            let (ior, cauchy_b) = match material.kind {
                MaterialKind::Dielectric { ior, cauchy_b, .. }
                | MaterialKind::RoughDielectric { ior, cauchy_b, .. } => (ior, cauchy_b),
                _ => (m.ior().unwrap_or(1.5), 0.0),
            };
            let [r, g, bl, _] = pbr.base_color_factor();
            t.pbr = Some(Pbr {
                base: Rgb::new(r, g, bl),
                metallic: pbr.metallic_factor(),
                roughness: pbr.roughness_factor(),
                transmission,
                ior,
                cauchy_b,
            });
        }
        let any = textured || t.emissive.is_some() || t.normal.is_some() || t.alpha != AlphaMode::Opaque;
        Ok(any.then_some(t))
    }

    /// A texture reference: its image (decoded on first use), sampler,
    /// coordinate set and `KHR_texture_transform`.
    fn texture_ref(
        &mut self,
        tex: &gltf::texture::Texture,
        set: u32,
        transform: Option<&serde_json::Value>,
        what: &str,
        b: &mut SceneBuilder,
    ) -> Result<TextureRef, SceneError> {
        let source = tex.source();
        let image = match self.images.get(&source.index()) {
            Some(&i) => i,
            None => {
                let image = self.decode(&source).map_err(|e| b.error(format!("{what}: {e}")))?;
                let i = b.add_image(image);
                self.images.insert(source.index(), i);
                i
            }
        };
        let s = tex.sampler();
        let wrap = |w: gltf::texture::WrappingMode| match w {
            gltf::texture::WrappingMode::ClampToEdge => Wrap::ClampToEdge,
            gltf::texture::WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
            gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
        };
        let filter = match s.mag_filter() {
            Some(gltf::texture::MagFilter::Nearest) => Filter::Nearest,
            _ => Filter::Linear,
        };
        let sampler = TextureSampler { wrap_u: wrap(s.wrap_s()), wrap_v: wrap(s.wrap_t()), filter };
        let mut r = TextureRef { image, sampler, tex_coord: 0, transform: TextureRef::IDENTITY };
        let mut set = set;
        if let Some(v) = transform {
            let pair = |key: &str, default: [f32; 2]| -> Result<[f32; 2], SceneError> {
                match v.get(key) {
                    None => Ok(default),
                    Some(x) => x
                        .as_array()
                        .filter(|a| a.len() == 2)
                        .and_then(|a| Some([a[0].as_f64()? as f32, a[1].as_f64()? as f32]))
                        .ok_or_else(|| b.error(format!("{what}: KHR_texture_transform {key} {x} is not two numbers"))),
                }
            };
            let offset = pair("offset", [0.0, 0.0])?;
            let scale = pair("scale", [1.0, 1.0])?;
            let rotation = match v.get("rotation") {
                None => 0.0,
                Some(x) => x
                    .as_f64()
                    .ok_or_else(|| b.error(format!("{what}: KHR_texture_transform rotation {x} is not a number")))?
                    as f32,
            };
            if let Some(c) = v.get("texCoord").and_then(serde_json::Value::as_u64) {
                set = c as u32;
            }
            r.transform = TextureRef::transform_from(offset, rotation, scale);
        }
        if set > 1 {
            b.warn(format!("{what}: texture coordinate set {set} is not read (only 0 and 1); set 0 is used"));
            set = 0;
        }
        r.tex_coord = set as u8;
        Ok(r)
    }

    /// Decodes a glTF image from its buffer view, data URI or file.
    fn decode(&self, image: &gltf::Image) -> Result<Image, String> {
        let name = match image.name() {
            Some(n) => format!("image {} `{n}`", image.index()),
            None => format!("image {}", image.index()),
        };
        match image.source() {
            gltf::image::Source::View { view, .. } => {
                let bytes = view_bytes(&view, self.buffers).map_err(|e| format!("{name}: {e}"))?;
                decode_image(bytes, &name)
            }
            gltf::image::Source::Uri { uri, .. } => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let Some((_, data)) = rest.split_once(";base64,") else {
                        return Err(format!("{name}: a data URI that is not base64"));
                    };
                    let bytes =
                        base64::decode(data).map_err(|e| format!("{name}: the data URI is not valid base64: {e}"))?;
                    return decode_image(&bytes, &name);
                }
                let relative = uri.strip_prefix("file://").or_else(|| uri.strip_prefix("file:")).unwrap_or(uri);
                if relative.contains("://") {
                    return Err(format!("{name}: `{uri}`: only relative paths, file: and data: URIs are supported"));
                }
                let decoded = urlencoding::decode(relative)
                    .map_err(|_| format!("{name}: the URI `{uri}` percent-decodes to bytes that are not UTF-8"))?;
                let file = self.base.join(decoded.as_ref());
                let bytes =
                    std::fs::read(&file).map_err(|e| format!("{name}: cannot read `{}`: {e}", file.display()))?;
                decode_image(&bytes, &format!("{name} ({})", file.display()))
            }
        }
    }
}

fn convert_material(m: &gltf::Material, name: &str, b: &mut SceneBuilder) -> Result<Material, SceneError> {
    let what = format!("material `{name}`");
    let pbr = m.pbr_metallic_roughness();
    let [r, g, bl, _] = pbr.base_color_factor();
    let base = Rgb::new(r, g, bl);
    let transmission = m.transmission().map_or(0.0, |t| t.transmission_factor());
    let (metallic, roughness) = (pbr.metallic_factor(), pbr.roughness_factor());
    let mut absorption = caustic_materials::Absorption::NONE;
    let kind = if transmission > 0.0 {
        if transmission < 1.0 {
            b.warn(format!(
                "{what}: transmissionFactor {transmission} is rendered as a fully transmissive smooth dielectric"
            ));
        }
        let ior = m.ior().unwrap_or(1.5);
        let cauchy_b = dispersion(m).map_err(|e| b.error(format!("{what}: {e}")))?(ior);
        if let Some(v) = m.volume() {
            let (c, d) = (Rgb::from_array(v.attenuation_color()), v.attenuation_distance());
            if !(c.is_finite() && c.min_component() >= 0.0 && c.max_component() <= 1.0) {
                return Err(b.error(format!(
                    "{what}: KHR_materials_volume attenuationColor {:?} must lie in [0, 1]",
                    c.to_array()
                )));
            }
            if d.is_nan() || d <= 0.0 {
                return Err(
                    b.error(format!("{what}: KHR_materials_volume attenuationDistance {d} must be a positive length"))
                );
            }
            absorption.back = caustic_materials::Absorption::from_attenuation(c, d);
        }
        Pbr { base, metallic, roughness, transmission, ior, cauchy_b }.kind()
    } else {
        Pbr { base, metallic, roughness, transmission, ior: 1.5, cauchy_b: 0.0 }.kind()
    };
    let emission = Rgb::from_array(m.emissive_factor()) * m.emissive_strength().unwrap_or(1.0);
    Ok(Material { kind, emission, two_sided: m.double_sided(), absorption })
}

fn add_light(
    b: &mut SceneBuilder,
    path: &Path,
    light: &gltf::khr_lights_punctual::Light,
    node: &gltf::Node,
    world: &Mat4,
    units: LightUnits,
) -> Result<(), SceneError> {
    use gltf::khr_lights_punctual::Kind;
    let what = format!("light `{}` on {}", light.name().unwrap_or("unnamed"), node_name(node));
    let scale = match units {
        LightUnits::Photometric => 1.0 / LUMENS_PER_WATT,
        LightUnits::Raw => 1.0,
    };
    let power = Rgb::from_array(light.color()) * (light.intensity() * scale);
    let position = world.transform_point3(Vec3::ZERO);
    let direction = world.transform_vector3(Vec3::NEG_Z).try_normalize().unwrap_or(Vec3::ZERO);
    let l = match light.kind() {
        Kind::Point => Light::Point { position, intensity: power },
        Kind::Spot { inner_cone_angle, outer_cone_angle } => {
            if !(0.0 <= inner_cone_angle && inner_cone_angle <= outer_cone_angle && outer_cone_angle > 0.0) {
                return Err(SceneError::new(
                    path,
                    format!(
                        "{what}: cone angles must satisfy 0 <= innerConeAngle ({inner_cone_angle}) <= outerConeAngle ({outer_cone_angle}) and outerConeAngle > 0"
                    ),
                ));
            }
            Light::Spot {
                position,
                direction,
                intensity: power,
                cos_inner: inner_cone_angle.cos(),
                cos_outer: outer_cone_angle.cos(),
            }
        }
        Kind::Directional => Light::Directional { direction, irradiance: power },
    };
    b.add_light(l, &what)
}

/// A perspective camera from a glTF camera and its node's world transform
/// (glTF cameras look along local -Z with +Y up).
fn perspective_camera(p: &gltf::camera::Perspective, world: &Mat4) -> Result<Camera, String> {
    let (width, height) = match p.aspect_ratio() {
        Some(a) if a.is_finite() && a > 0.0 => {
            let w = (IMAGE_HEIGHT as f32 * a).round();
            if !(1.0..=65536.0).contains(&w) {
                return Err(format!("aspectRatio {a} gives an image width of {w} pixels at height {IMAGE_HEIGHT}"));
            }
            (w as u32, IMAGE_HEIGHT)
        }
        Some(a) => return Err(format!("aspectRatio {a} must be a positive number")),
        None => (IMAGE_HEIGHT, IMAGE_HEIGHT),
    };
    let position = world.transform_point3(Vec3::ZERO);
    let forward = world.transform_vector3(Vec3::NEG_Z).try_normalize();
    let up = world.transform_vector3(Vec3::Y);
    let forward = forward.ok_or("its node's transform collapses the view direction")?;
    Camera::look_at(position, position + forward, up, p.yfov(), width, height)
        .ok_or_else(|| "its node's transform makes the up direction parallel to the view direction".to_string())
}

/// The Cauchy coefficient, as a function of n_d, from `KHR_materials_dispersion`,
/// which the gltf crate does not model: its `dispersion` is `20 / V_d`, and 0
/// (the default) means none.
fn dispersion(m: &gltf::Material) -> Result<impl Fn(f32) -> f32, String> {
    let d = match m.extension_value("KHR_materials_dispersion").and_then(|e| e.get("dispersion")) {
        None => 0.0,
        Some(v) => v.as_f64().ok_or_else(|| format!("KHR_materials_dispersion: dispersion {v} is not a number"))?,
    };
    if !(d.is_finite() && d >= 0.0) {
        return Err(format!("KHR_materials_dispersion: dispersion {d} must be a finite number >= 0"));
    }
    Ok(move |n_d: f32| if d == 0.0 { 0.0 } else { caustic_materials::cauchy_b_from_abbe(n_d, (20.0 / d) as f32) })
}
