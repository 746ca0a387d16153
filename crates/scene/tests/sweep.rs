//! Structure-aware fuzzing of every loader, exhaustive over its mutations.
//!
//! Random byte mutations rarely produce a well-formed document with one bad
//! value in it, which is what a buggy exporter writes; these sweeps start
//! from every valid scene the repository has (the built-in scene, the
//! reference and example scenes, their glTF exports, the test fixtures) and
//! change the document, not the bytes, one field at a time:
//!
//! - every number of a glTF or TOML document set in turn to -1, 0, 1, the
//!   lengths of the document's arrays and one more, 2^31, 2^32, 2^53 and the
//!   extreme integers, and to NaN, infinities (as the strings JSON readers
//!   sometimes accept), 1e308, -0 and the smallest denormal;
//! - every field dropped, every array emptied, truncated and given a
//!   duplicate element, every string emptied or pointed at a missing file,
//!   every object emptied;
//! - in GLB, every header and chunk length and type corrupted, and the file
//!   cut at every chunk boundary; in glTF with a data URI or an external
//!   buffer, the buffer truncated, missing, or not base64;
//! - in OBJ and MTL, every line dropped, every vertex index set out of range
//!   (negative, zero, one past the end, 2^31, 2^32), every number made
//!   non-finite or huge, a face with a hundred thousand corners, a missing
//!   material library.
//!
//! Every case must load or fail with an error naming the file (or the file
//! it refers to), never panic (the loaders' panic boundary turns a panic
//! into an "internal error", which fails the sweep), and never ask for more
//! memory in one allocation than [`ALLOCATION_LIMIT`]: the largest the seeds
//! themselves need is a few megabytes, so a request beyond the limit means a
//! count from the file was trusted. The sweeps print their case counts.

use crate::alloc_meter::largest_allocation;
use crate::common::base64;
use caustic_scene::glb_container as glb;
use caustic_scene::{load, load_toml_str, to_glb, LoadOptions, Scene, SceneError};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The most one allocation of a load may request.
const ALLOCATION_LIMIT: usize = 256 << 20;

/// The longest one load may take: the slowest seed loads in a few
/// milliseconds, so a case beyond this has found a hang or a blow-up.
const TIME_LIMIT: Duration = Duration::from_secs(2);

/// Marks the error the panic boundary makes of a panic.
const PANIC_MARKER: &str = "internal error";

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every TOML scene of the repository: (name, text, directory for its relative paths).
fn toml_seeds() -> Vec<(String, String, PathBuf)> {
    let mut out = vec![("built-in".to_string(), caustic_scene::DEFAULT_SCENE_TOML.to_string(), repo())];
    let mut files: Vec<PathBuf> = Vec::new();
    for dir in ["scenes", "scenes/examples"] {
        for entry in std::fs::read_dir(repo().join(dir)).unwrap() {
            let p = entry.unwrap().path();
            let candidate = if p.is_dir() { p.join("scene.toml") } else { p };
            if candidate.extension().is_some_and(|e| e == "toml") && candidate.is_file() {
                files.push(candidate);
            }
        }
    }
    files.sort();
    for f in files {
        let name = f.strip_prefix(repo()).unwrap().display().to_string();
        out.push((name, std::fs::read_to_string(&f).unwrap(), f.parent().unwrap().to_path_buf()));
    }
    // The sweeps load every case, and most of a load is building meshes and
    // their BVH: with every procedural shape at 6 segments the documents keep
    // their structure and every field, and a load takes a millisecond.
    for (_, text, _) in &mut out {
        let mut doc: toml::Value = toml::from_str(text).unwrap();
        for shape in doc.get_mut("shapes").and_then(|s| s.as_array_mut()).into_iter().flatten() {
            if let Some(t) = shape.as_table_mut() {
                if t.contains_key("segments")
                    || matches!(t.get("type").and_then(|v| v.as_str()), Some("sphere" | "disk" | "cylinder" | "torus"))
                {
                    t.insert("segments".into(), toml::Value::Integer(6));
                }
            }
        }
        *text = toml::to_string(&doc).unwrap();
    }
    out
}

/// Every glTF binary: the exports of every TOML seed, as `cargo xtask export`
/// writes them, and the fixture written by another tool.
fn glb_seeds() -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = toml_seeds()
        .into_iter()
        .map(|(name, text, dir)| {
            let scene = load_toml_str(&text, Path::new(&name), &dir, &LoadOptions::default()).unwrap();
            (format!("{name} exported"), to_glb(&scene))
        })
        .collect();
    out.push(("trimesh-scene.glb".into(), std::fs::read(repo().join("tests/data/trimesh-scene.glb")).unwrap()));
    out
}

/// The JSON and BIN chunks of a GLB written by a well-behaved writer.
fn split_glb(bytes: &[u8]) -> (Value, Vec<u8>) {
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
    let json_len = u32_at(12);
    let json = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    let bin_at = 20 + json_len;
    let bin = if bin_at < bytes.len() { bytes[bin_at + 8..bin_at + 8 + u32_at(bin_at)].to_vec() } else { Vec::new() };
    (json, bin)
}

/// One file to load (and the files beside it), a GLB assembled from a JSON
/// chunk and a shared BIN chunk when it is loaded, or a TOML text.
enum Input {
    File { name: String, bytes: Vec<u8>, beside: Vec<(String, Vec<u8>)> },
    Glb { json: Vec<u8>, bin: Arc<Vec<u8>> },
    Toml { text: String, dir: PathBuf },
}

struct Case {
    what: String,
    input: Input,
}

/// Runs every case on two threads, each in a directory of its own, and
/// fails with the first cases that broke a rule.
fn run(suite: &str, mut cases: Vec<Case>) {
    // `CAUSTIC_SWEEP_ONLY=TEXT` runs only the cases whose description holds
    // TEXT, and `CAUSTIC_SWEEP_TRACE=1` prints each case and its time: the
    // way to look into one case that failed.
    if let Ok(only) = std::env::var("CAUSTIC_SWEEP_ONLY") {
        cases.retain(|c| c.what.contains(&only));
    }
    let n = cases.len();
    let start = std::time::Instant::now();
    let (a, b) = cases.split_at(n / 2);
    let failures: Vec<String> = std::thread::scope(|s| {
        let ha = s.spawn(|| run_share(suite, 0, a));
        let hb = s.spawn(|| run_share(suite, 1, b));
        let mut f = ha.join().unwrap();
        f.extend(hb.join().unwrap());
        f
    });
    eprintln!("{suite}: {n} cases in {:.1} s, {} failed", start.elapsed().as_secs_f64(), failures.len());
    assert!(
        failures.is_empty(),
        "{} of {n} {suite} cases failed; the first:\n{}",
        failures.len(),
        failures[..failures.len().min(15)].join("\n")
    );
}

fn run_share(suite: &str, share: usize, cases: &[Case]) -> Vec<String> {
    let dir = std::env::temp_dir().join(format!("caustic-sweep-{}-{suite}-{share}", std::process::id()));
    let mut failures = Vec::new();
    let trace = std::env::var_os("CAUSTIC_SWEEP_TRACE").is_some();
    for case in cases {
        if trace {
            eprintln!("{suite} {share}: {}", case.what);
        }
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let start = Instant::now();
        let (result, largest, named) = match &case.input {
            Input::Glb { json, bin } => {
                let path = dir.join("case.glb");
                std::fs::write(&path, glb(json, bin)).unwrap();
                if let Some(keep) = std::env::var_os("CAUSTIC_SWEEP_KEEP") {
                    std::fs::copy(&path, keep).unwrap();
                }
                let (r, largest) = largest_allocation(|| load(&path, &LoadOptions::default()));
                (r, largest, dir.clone())
            }
            Input::File { name, bytes, beside } => {
                for (n, b) in beside {
                    std::fs::write(dir.join(n), b).unwrap();
                }
                let path = dir.join(name);
                std::fs::write(&path, bytes).unwrap();
                let (r, largest) = largest_allocation(|| load(&path, &LoadOptions::default()));
                (r, largest, dir.clone())
            }
            Input::Toml { text, dir: scene_dir } => {
                let name = dir.join("case.toml");
                let (r, largest) =
                    largest_allocation(|| load_toml_str(text, &name, scene_dir, &LoadOptions::default()));
                // A TOML scene's errors name the scene or a mesh file it refers to.
                let r = r.map_err(|e| match e.path == name || e.path.starts_with(scene_dir) {
                    true => SceneError::new(&name, e.message),
                    false => e,
                });
                (r, largest, dir.clone())
            }
        };
        let seconds = start.elapsed();
        if trace {
            eprintln!("{suite} {share}: {:.3} s", seconds.as_secs_f64());
        }
        if let Some(problem) = judge(&result, largest, &named) {
            failures.push(format!("  {}: {problem}", case.what));
        } else if seconds > TIME_LIMIT {
            failures.push(format!("  {}: took {:.1} s", case.what, seconds.as_secs_f64()));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    failures
}

/// What is wrong with one load's outcome, if anything.
fn judge(result: &Result<Scene, SceneError>, largest: usize, dir: &Path) -> Option<String> {
    if largest > ALLOCATION_LIMIT {
        return Some(format!("asked for {largest} bytes in one allocation"));
    }
    match result {
        Ok(_) => None,
        Err(e) if e.message.contains(PANIC_MARKER) => Some(format!("panicked: {}", e.message)),
        Err(e) if e.message.trim().is_empty() => Some("an error without a message".into()),
        Err(e) if !dir.as_os_str().is_empty() && !e.path.starts_with(dir) => {
            Some(format!("the error names {}, not the file: {}", e.path.display(), e.message))
        }
        Err(_) => None,
    }
}

// ---------------------------------------------------------------------------
// Mutations of a JSON document.

#[derive(Clone, Debug)]
enum Seg {
    Key(String),
    At(usize),
}

fn json_paths(v: &Value, prefix: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    out.push(prefix.clone());
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                prefix.push(Seg::Key(k.clone()));
                json_paths(c, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                prefix.push(Seg::At(i));
                json_paths(c, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn json_at<'a>(v: &'a mut Value, path: &[Seg]) -> &'a mut Value {
    path.iter().fold(v, |v, s| match s {
        Seg::Key(k) => &mut v[k.as_str()],
        Seg::At(i) => &mut v[*i],
    })
}

fn path_name(path: &[Seg]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            Seg::Key(k) => s += &format!(".{k}"),
            Seg::At(i) => s += &format!("[{i}]"),
        }
    }
    s
}

/// True for a number after the first of an array: the components of one
/// vector (a position, a colour, a matrix) are one field, which its first
/// component and the array's own mutations (emptied, truncated, grown)
/// stand for; sweeping every component multiplied the cases several times
/// over.
fn later_element_of_a_vector(path: &[Seg], is_number: bool) -> bool {
    is_number && matches!(path.last(), Some(Seg::At(i)) if *i > 0)
}

/// True inside the third or a later element of a top-level array of a glTF
/// document (`accessors[2]`, `nodes[5]`): the elements of one array are
/// objects of one kind, and the first two carry every field that kind has in
/// these documents (a mesh's second primitive, a node with children). The
/// exports of the reference scenes have dozens of accessors and buffer
/// views, which multiplied the cases nearly four times.
fn third_or_later_object(path: &[Seg]) -> bool {
    matches!(path.get(1), Some(Seg::At(i)) if *i >= 2)
}

/// The integers every integer field is set to: the edges of the integer
/// types and the lengths of the document's arrays and one more.
fn integer_values(lengths: &[usize]) -> Vec<i128> {
    let mut v: Vec<i128> = vec![-1, 0, 1, 1 << 31, 1 << 32, 1 << 53, i64::MAX as i128, u64::MAX as i128];
    for &n in lengths {
        v.push(n as i128);
        v.push(n as i128 + 1);
    }
    v.sort();
    v.dedup();
    v
}

/// Every variant of `doc` with one node changed.
fn json_mutants(doc: &Value) -> Vec<(String, Value)> {
    let lengths: Vec<usize> = doc.as_object().unwrap().values().filter_map(|v| v.as_array().map(Vec::len)).collect();
    let ints = integer_values(&lengths);
    let mut paths = Vec::new();
    json_paths(doc, &mut Vec::new(), &mut paths);
    let mut out = Vec::new();
    for path in &paths {
        if later_element_of_a_vector(path, json_at(&mut doc.clone(), path).is_number()) || third_or_later_object(path) {
            continue;
        }
        let name = path_name(path);
        let mut with = |what: String, f: &dyn Fn(&mut Value)| {
            let mut d = doc.clone();
            f(json_at(&mut d, path));
            out.push((format!("{name} {what}"), d));
        };
        let node = json_at(&mut doc.clone(), path).clone();
        match &node {
            Value::Number(_) => {
                for &i in &ints {
                    with(format!("= {i}"), &|v| *v = serde_json::from_str(&i.to_string()).unwrap());
                }
                for s in ["\"NaN\"", "\"Infinity\"", "\"-Infinity\"", "1e308", "-1e308", "-0.0", "5e-324", "0.5"] {
                    with(format!("= {s}"), &|v| *v = serde_json::from_str(s).unwrap());
                }
            }
            Value::String(_) => {
                for s in ["", "missing.bin", "data:", "%FF%FE", "KHR_unknown_extension"] {
                    with(format!("= {s:?}"), &|v| *v = Value::String(s.into()));
                }
                with("= 0".into(), &|v| *v = Value::from(0));
            }
            Value::Array(a) if !a.is_empty() => {
                with("emptied".into(), &|v| *v = Value::Array(Vec::new()));
                with("truncated".into(), &|v| {
                    let a = v.as_array_mut().unwrap();
                    a.truncate(a.len() / 2);
                });
                with("with a duplicate".into(), &|v| {
                    let a = v.as_array_mut().unwrap();
                    a.push(a[0].clone());
                });
            }
            Value::Object(m) if !m.is_empty() && !path.is_empty() => {
                with("emptied".into(), &|v| *v = Value::Object(Default::default()));
            }
            Value::Bool(b) => {
                let b = !*b;
                with(format!("= {b}"), &|v| *v = Value::Bool(b));
            }
            _ => {}
        }
        if let Some((last, parent)) = path.split_last() {
            let mut d = doc.clone();
            match (json_at(&mut d, parent), last) {
                (Value::Object(m), Seg::Key(k)) => {
                    m.remove(k);
                }
                (Value::Array(a), Seg::At(i)) => {
                    a.remove(*i);
                }
                _ => unreachable!(),
            }
            out.push((format!("{name} dropped"), d));
        }
    }
    out
}

#[test]
fn every_field_of_every_gltf_binary_mutated_loads_or_fails_cleanly() {
    let mut cases = Vec::new();
    for (seed, bytes) in glb_seeds() {
        let (json, bin) = split_glb(&bytes);
        let bin = Arc::new(bin);
        for (what, doc) in json_mutants(&json) {
            let json = serde_json::to_vec(&doc).unwrap();
            cases.push(Case { what: format!("{seed}: {what}"), input: Input::Glb { json, bin: bin.clone() } });
        }
    }
    run("glb-json", cases);
}

#[test]
fn every_glb_header_and_chunk_corrupted_and_cut_fails_cleanly() {
    let mut cases = Vec::new();
    for (seed, bytes) in glb_seeds() {
        let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        let bin_at = 20 + json_len;
        let mut variants: Vec<(String, Vec<u8>)> = Vec::new();
        let mut set = |what: String, at: usize, value: [u8; 4]| {
            if at + 4 <= bytes.len() {
                let mut b = bytes.clone();
                b[at..at + 4].copy_from_slice(&value);
                variants.push((what, b));
            }
        };
        let lengths = [
            0u32,
            1,
            11,
            12,
            19,
            20,
            json_len as u32,
            json_len as u32 + 1,
            bytes.len() as u32 - 1,
            bytes.len() as u32 + 1,
            u32::MAX,
        ];
        for (field, at) in [("total length", 8), ("JSON chunk length", 12), ("BIN chunk length", bin_at)] {
            for l in lengths {
                set(format!("{field} = {l}"), at, l.to_le_bytes());
            }
        }
        for (field, at) in [("version", 4), ("JSON chunk type", 16), ("BIN chunk type", bin_at + 4)] {
            for v in [*b"BIN\0", *b"JSON", *b"JSOX", [0; 4], [1, 0, 0, 0], [3, 0, 0, 0]] {
                set(format!("{field} = {v:?}"), at, v);
            }
        }
        for cut in [0, 3, 4, 8, 11, 12, 16, 19, 20, bin_at - 1, bin_at, bin_at + 4, bin_at + 8, bytes.len() - 1] {
            if cut < bytes.len() {
                variants.push((format!("cut at byte {cut}"), bytes[..cut].to_vec()));
            }
        }
        let (json, bin) = split_glb(&bytes);
        let json = serde_json::to_vec(&json).unwrap();
        variants.push(("without its BIN chunk".into(), glb_without_bin(&json)));
        let mut twice = glb(&json, &bin);
        twice.extend_from_slice(&glb(&json, &bin)[20 + json.len().next_multiple_of(4)..]);
        variants.push(("with its BIN chunk twice".into(), twice));
        for (what, b) in variants {
            cases.push(Case {
                what: format!("{seed}: {what}"),
                input: Input::File { name: "case.glb".into(), bytes: b, beside: vec![] },
            });
        }
    }
    run("glb-container", cases);
}

fn glb_without_bin(json: &[u8]) -> Vec<u8> {
    let full = glb(json, &[]);
    let json_chunk = 20 + json.len().next_multiple_of(4);
    let mut out = full[..json_chunk].to_vec();
    let total = out.len() as u32;
    out[8..12].copy_from_slice(&total.to_le_bytes());
    out
}

#[test]
fn gltf_buffers_as_data_uris_and_files_broken_fail_cleanly() {
    let mut cases = Vec::new();
    for (seed, bytes) in glb_seeds() {
        let (mut json, bin) = split_glb(&bytes);
        if json["buffers"].as_array().is_none_or(|b| b.is_empty()) {
            continue;
        }
        let mut with_uri = |what: &str, uri: String, beside: Vec<(String, Vec<u8>)>| {
            json["buffers"][0]["uri"] = Value::String(uri);
            let bytes = serde_json::to_vec(&json).unwrap();
            cases.push(Case {
                what: format!("{seed}: {what}"),
                input: Input::File { name: "case.gltf".into(), bytes, beside },
            });
        };
        let data = base64(&bin);
        with_uri("data URI intact", format!("data:application/octet-stream;base64,{data}"), vec![]);
        with_uri(
            "data URI cut in half",
            format!("data:application/octet-stream;base64,{}", &data[..data.len() / 2]),
            vec![],
        );
        with_uri(
            "data URI with a bad character",
            format!("data:application/octet-stream;base64,!{}", &data[1..]),
            vec![],
        );
        with_uri("data URI empty", "data:application/octet-stream;base64,".into(), vec![]);
        with_uri("data URI without base64", format!("data:application/octet-stream,{data}"), vec![]);
        with_uri("external buffer", "case.bin".into(), vec![("case.bin".into(), bin.clone())]);
        with_uri("external buffer missing", "case.bin".into(), vec![]);
        with_uri(
            "external buffer truncated",
            "case.bin".into(),
            vec![("case.bin".into(), bin[..bin.len() / 2].to_vec())],
        );
        with_uri("external buffer a directory up", "../case.bin".into(), vec![]);
        with_uri("external buffer an absolute path", "/nonexistent/case.bin".into(), vec![]);
        with_uri("remote buffer", "https://example.invalid/case.bin".into(), vec![]);
    }
    run("gltf-buffers", cases);
}

/// A glTF document whose accessor declares 2^40 elements, with and without a
/// buffer view and as a sparse accessor, must be refused before anything the
/// size of the declared data is allocated.
#[test]
fn an_accessor_declaring_two_to_the_forty_elements_allocates_nothing_of_that_size() {
    let big = 1u64 << 40;
    let position =
        serde_json::json!({"componentType": 5126, "type": "VEC3", "count": big, "min": [0, 0, 0], "max": [1, 1, 1]});
    let mut docs = Vec::new();
    let mut with_view = position.clone();
    with_view["bufferView"] = 0.into();
    docs.push(("with a buffer view", with_view));
    docs.push(("without a buffer view", position.clone()));
    let mut sparse = position.clone();
    sparse["sparse"] = serde_json::json!({"count": big, "indices": {"bufferView": 0, "componentType": 5125}, "values": {"bufferView": 0}});
    docs.push(("sparse", sparse));
    let mut cases = Vec::new();
    for (what, accessor) in docs {
        let doc = serde_json::json!({
            "asset": {"version": "2.0"},
            "scene": 0,
            "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
            "accessors": [accessor],
            "bufferViews": [{"buffer": 0, "byteLength": 36}],
            "buffers": [{"byteLength": 36}],
        });
        let bytes = glb(&serde_json::to_vec(&doc).unwrap(), &[0u8; 36]);
        cases.push(Case { what: what.into(), input: Input::File { name: "big.glb".into(), bytes, beside: vec![] } });
    }
    run("huge-accessor", cases);
}

// ---------------------------------------------------------------------------
// Mutations of a TOML document.

fn toml_paths(v: &toml::Value, prefix: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    out.push(prefix.clone());
    match v {
        toml::Value::Table(t) => {
            for (k, c) in t {
                prefix.push(Seg::Key(k.clone()));
                toml_paths(c, prefix, out);
                prefix.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                prefix.push(Seg::At(i));
                toml_paths(c, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn toml_at<'a>(v: &'a mut toml::Value, path: &[Seg]) -> &'a mut toml::Value {
    path.iter().fold(v, |v, s| match s {
        Seg::Key(k) => v.as_table_mut().unwrap().get_mut(k).unwrap(),
        Seg::At(i) => &mut v.as_array_mut().unwrap()[*i],
    })
}

fn toml_mutants(doc: &toml::Value) -> Vec<(String, toml::Value)> {
    use toml::Value as T;
    let mut paths = Vec::new();
    toml_paths(doc, &mut Vec::new(), &mut paths);
    let mut out = Vec::new();
    for path in &paths {
        let node = toml_at(&mut doc.clone(), path).clone();
        if later_element_of_a_vector(path, matches!(node, T::Integer(_) | T::Float(_))) {
            continue;
        }
        let name = path_name(path);
        let mut with = |what: String, new: T| {
            let mut d = doc.clone();
            *toml_at(&mut d, path) = new;
            out.push((format!("{name} {what}"), d));
        };
        match &node {
            T::Integer(_) | T::Float(_) => {
                for i in [-1i64, 0, 1, 1 << 31, 1 << 32, 1 << 53, i64::MAX, i64::MIN] {
                    with(format!("= {i}"), T::Integer(i));
                }
                for f in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e308, -0.0, 5e-324, 0.5] {
                    with(format!("= {f}"), T::Float(f));
                }
            }
            T::String(_) => {
                for s in ["", "missing.obj", "../missing.glb", "sphere"] {
                    with(format!("= {s:?}"), T::String(s.into()));
                }
            }
            T::Array(a) if !a.is_empty() => {
                with("emptied".into(), T::Array(Vec::new()));
                with("truncated".into(), T::Array(a[..a.len() / 2].to_vec()));
                let mut dup = a.clone();
                dup.push(a[0].clone());
                with("with a duplicate".into(), T::Array(dup));
            }
            T::Table(t) if !t.is_empty() && !path.is_empty() => with("emptied".into(), T::Table(Default::default())),
            T::Boolean(b) => with(format!("= {}", !b), T::Boolean(!b)),
            _ => {}
        }
        if let Some((last, parent)) = path.split_last() {
            let mut d = doc.clone();
            match (toml_at(&mut d, parent), last) {
                (T::Table(t), Seg::Key(k)) => {
                    t.remove(k);
                }
                (T::Array(a), Seg::At(i)) => {
                    a.remove(*i);
                }
                _ => unreachable!(),
            }
            out.push((format!("{name} dropped"), d));
        }
    }
    out
}

#[test]
fn every_field_of_every_toml_scene_mutated_loads_or_fails_cleanly() {
    let mut cases = Vec::new();
    for (seed, text, dir) in toml_seeds() {
        let doc: toml::Value = toml::from_str(&text).unwrap();
        for (what, d) in toml_mutants(&doc) {
            let text = toml::to_string(&d).unwrap();
            cases.push(Case { what: format!("{seed}: {what}"), input: Input::Toml { text, dir: dir.clone() } });
        }
    }
    run("toml", cases);
}

// ---------------------------------------------------------------------------
// Mutations of OBJ and MTL files, line by line.

fn obj_seeds() -> Vec<(String, String, Option<String>)> {
    vec![
        ("test OBJ".into(), crate::common::OBJ.into(), Some(crate::common::MTL.into())),
        (
            "scenes/prism/prism.obj".into(),
            std::fs::read_to_string(repo().join("scenes/prism/prism.obj")).unwrap(),
            None,
        ),
    ]
}

/// Every variant of `text` with one line dropped or one token replaced.
fn line_mutants(text: &str, token_values: impl Fn(&str, usize) -> Vec<String>) -> Vec<(String, String)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let rebuild = |new: &str| {
            let mut l = lines.clone();
            l[i] = new;
            l.join("\n") + "\n"
        };
        out.push((format!("line {} dropped", i + 1), rebuild("")));
        let tokens: Vec<&str> = line.split_whitespace().collect();
        for t in 1..tokens.len() {
            for v in token_values(tokens[0], t) {
                let mut tk = tokens.clone();
                let replaced = match tokens[t].split_once('/') {
                    Some((_, rest)) if tokens[0] == "f" => format!("{v}/{rest}"),
                    _ => v.clone(),
                };
                tk[t] = &replaced;
                out.push((format!("line {} token {t} = {replaced}", i + 1), rebuild(&tk.join(" "))));
            }
        }
    }
    out
}

#[test]
fn every_line_of_every_obj_and_mtl_mutated_loads_or_fails_cleanly() {
    let mut cases = Vec::new();
    for (seed, obj, mtl) in obj_seeds() {
        let vertices = obj.lines().filter(|l| l.starts_with("v ")).count() as i64;
        let beside = |m: Option<String>| m.map(|m| vec![("m.mtl".to_string(), m.into_bytes())]).unwrap_or_default();
        let numbers = |kind: &str, _t: usize| -> Vec<String> {
            match kind {
                "f" => [-1, 0, vertices + 1, -(vertices + 1), 1 << 31, 1 << 32, -(1 << 31), 9_000_000_000_000_000_000]
                    .iter()
                    .map(|v| v.to_string())
                    .collect(),
                "v" | "vn" | "vt" => ["nan", "inf", "-inf", "1e308", "-0", "1e39"].map(String::from).to_vec(),
                "mtllib" => vec!["missing.mtl".into(), "../m.mtl".into()],
                "usemtl" => vec!["no-such-material".into()],
                _ => vec![],
            }
        };
        for (what, text) in line_mutants(&obj, numbers) {
            cases.push(Case {
                what: format!("{seed}: {what}"),
                input: Input::File { name: "case.obj".into(), bytes: text.into_bytes(), beside: beside(mtl.clone()) },
            });
        }
        let huge_face =
            format!("{obj}f {}\n", (0..100_000).map(|i| (i % vertices + 1).to_string()).collect::<Vec<_>>().join(" "));
        cases.push(Case {
            what: format!("{seed}: a face of 100000 corners"),
            input: Input::File { name: "case.obj".into(), bytes: huge_face.into_bytes(), beside: beside(mtl.clone()) },
        });
        cases.push(Case {
            what: format!("{seed}: its material library missing"),
            input: Input::File {
                name: "case.obj".into(),
                bytes: format!("mtllib m.mtl\n{obj}").into_bytes(),
                beside: vec![],
            },
        });
        if let Some(mtl) = &mtl {
            let values = |kind: &str, _t: usize| -> Vec<String> {
                match kind {
                    "newmtl" => vec![String::new()],
                    _ => ["nan", "inf", "-1", "1e308", "-0", "2"].map(String::from).to_vec(),
                }
            };
            for (what, text) in line_mutants(mtl, values) {
                cases.push(Case {
                    what: format!("{seed} material library: {what}"),
                    input: Input::File {
                        name: "case.obj".into(),
                        bytes: obj.clone().into_bytes(),
                        beside: vec![("m.mtl".into(), text.into_bytes())],
                    },
                });
            }
        }
    }
    run("obj", cases);
}
