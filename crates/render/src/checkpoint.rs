//! Checkpoints: the whole progressive state of a render in one file, so that a render killed at any moment
//! resumes from its last checkpoint and ends in the image it would have made uninterrupted, bit for bit.
//!
//! A checkpoint holds what cannot be recomputed cheaply and exactly: per-point or per-pixel statistics, film sums,
//! the photon map of pm, the error estimate's series, counters and the pass index. What is deterministic in the
//! seed and the options (the measurement points of ppm, pppm and pm, the initial radii) is recomputed on resume
//! by the same code, and every pass draws its random numbers from streams keyed by its index, so nothing of the
//! random state needs keeping.
//!
//! The file: the 8 bytes `CAUSTCKP`, the format version (u32, little-endian), the header's length (u64) and the
//! header, the integrator's state, then the length of all that (u64) and its CRC-32 (u32). Header and state are
//! postcard-encoded. It is written to a temporary file beside the target, flushed to disk and renamed over the
//! target, so that a reader finds either the previous checkpoint or the new one whole; a file cut short or with a
//! flipped bit fails its length or checksum and is refused before anything is decoded.

use serde::{Deserialize, Serialize};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The version of the file layout and of every integrator's state; a checkpoint of another version is refused.
pub const CHECKPOINT_FORMAT: u32 = 1;

const MAGIC: [u8; 8] = *b"CAUSTCKP";

/// Bytes after the body: its length (u64) and its CRC-32 (u32).
const TRAILER: usize = 12;

/// Where and how often a render writes its checkpoint.
#[derive(Clone, Debug)]
pub struct CheckpointSettings {
    pub path: PathBuf,
    /// Seconds between checkpoints; one is written after the pass that ends such an interval, and one after the
    /// last pass whatever the interval (0: after every pass).
    pub every_seconds: f64,
    /// The caller's own record of the render (the command line, for `caustic resume`), kept verbatim.
    pub context: String,
}

/// The render loop's own progress, carried across processes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// The passes done, as ranges of pass indices `[start, end)`, ascending and disjoint: one range for a render,
    /// several for a merge of slices with gaps between them.
    pub ranges: Vec<(u64, u64)>,
    pub passes: u64,
    /// Seconds of rendering over every process so far.
    pub render_seconds: f64,
    pub photons_emitted: u64,
    pub paths_traced: u64,
    pub pass_seconds: Vec<f64>,
    pub estimated_relmse: Vec<Option<f64>>,
    /// (render seconds, estimated relMSE) of every pass with an estimate, for the forecast of `--target-error`.
    pub history: Vec<(f64, f64)>,
    pub error_image_seconds: f64,
}

/// What says which render a checkpoint belongs to, and how far it got.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointHeader {
    /// The version of Caustic that wrote it: another version may compute a pass differently, so it is refused.
    pub caustic_version: String,
    /// The caller's identity of the scene ([`crate::RenderOptions::scene_id`]).
    pub scene_id: String,
    /// Every option that decides the image ([`fingerprint`]).
    pub fingerprint: String,
    /// The integrator, resolved (`auto` is never stored).
    pub integrator: String,
    /// [`CheckpointSettings::context`].
    pub context: String,
    pub progress: Progress,
}

/// A checkpoint read and checked: its header, and the integrator's state still encoded.
pub struct Checkpoint {
    pub header: CheckpointHeader,
    pub path: PathBuf,
    bytes: Vec<u8>,
    state: std::ops::Range<usize>,
}

impl std::fmt::Debug for Checkpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Checkpoint")
            .field("path", &self.path)
            .field("header", &self.header)
            .field("state_bytes", &self.state.len())
            .finish()
    }
}

impl Checkpoint {
    /// Reads the checkpoint at `path`, refusing a file that is not a checkpoint, of another format version, cut
    /// short, corrupt, or written by another version of Caustic; the error names the file and the problem.
    pub fn read(path: &Path) -> Result<Checkpoint, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("{}: cannot read the checkpoint: {e}", path.display()))?;
        Self::from_bytes(bytes, path)
    }

    fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<Checkpoint, String> {
        let fail = |what: String| Err(format!("{}: {what}", path.display()));
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return fail("not a Caustic checkpoint".into());
        }
        if bytes.len() < MAGIC.len() + 4 {
            return fail("the checkpoint is cut short".into());
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if version != CHECKPOINT_FORMAT {
            return fail(format!(
                "checkpoint format version {version}; this Caustic ({}) reads version {CHECKPOINT_FORMAT} only",
                env!("CARGO_PKG_VERSION")
            ));
        }
        if bytes.len() < 20 + TRAILER {
            return fail(format!("the checkpoint is cut short ({} bytes)", bytes.len()));
        }
        let body = bytes.len() - TRAILER;
        let stated = u64::from_le_bytes(bytes[body..body + 8].try_into().expect("8 bytes"));
        if stated != body as u64 {
            return fail(format!(
                "the checkpoint is cut short or has bytes appended: {} bytes where its trailer says {}",
                bytes.len(),
                stated.saturating_add(TRAILER as u64)
            ));
        }
        let crc = u32::from_le_bytes(bytes[body + 8..].try_into().expect("4 bytes"));
        if crc32fast::hash(&bytes[..body]) != crc {
            return fail("the checkpoint is corrupt (its checksum does not match its contents)".into());
        }
        let header_len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
        let header_end = 20usize.checked_add(header_len as usize).filter(|&e| e <= body);
        let Some(header_end) = header_end else { return fail("the checkpoint's header is malformed".into()) };
        let header: CheckpointHeader = match postcard::from_bytes(&bytes[20..header_end]) {
            Ok(h) => h,
            Err(e) => return fail(format!("the checkpoint's header is malformed: {e}")),
        };
        if header.caustic_version != env!("CARGO_PKG_VERSION") {
            return fail(format!(
                "the checkpoint was written by Caustic {}, and this is {}: another version may render a pass differently",
                header.caustic_version,
                env!("CARGO_PKG_VERSION")
            ));
        }
        Ok(Checkpoint { header, path: path.to_path_buf(), bytes, state: header_end..body })
    }

    /// The integrator's encoded state.
    pub(crate) fn state(&self) -> &[u8] {
        &self.bytes[self.state.clone()]
    }
}

/// True when the file at `path` begins as a checkpoint does, whatever its state.
pub fn is_checkpoint(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 8];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok() && head == MAGIC
}

impl std::fmt::Display for Checkpoint {
    /// What `caustic info` prints of a checkpoint.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (h, p) = (&self.header, &self.header.progress);
        writeln!(
            f,
            "checkpoint:      {} (format {CHECKPOINT_FORMAT}, Caustic {})",
            self.path.display(),
            h.caustic_version
        )?;
        writeln!(f, "scene:           {}", h.scene_id)?;
        writeln!(f, "options:         {}", h.fingerprint)?;
        let ranges: Vec<String> = p.ranges.iter().map(|(a, b)| format!("{a}..{b}")).collect();
        writeln!(f, "integrator:      {}", h.integrator)?;
        writeln!(f, "passes:          {} ({})", p.passes, ranges.join(", "))?;
        writeln!(f, "photons:         {}", p.photons_emitted)?;
        if p.paths_traced > 0 {
            writeln!(f, "camera paths:    {}", p.paths_traced)?;
        }
        writeln!(f, "render seconds:  {:.3}", p.render_seconds)?;
        if let Some(Some(e)) = p.estimated_relmse.last() {
            writeln!(f, "estimated relMSE: {e:.4e}")?;
        }
        Ok(())
    }
}

/// True when `ranges` is one range, or none: a render that can go on with the next pass.
pub(crate) fn contiguous(ranges: &[(u64, u64)]) -> bool {
    ranges.len() <= 1
}

/// Counts and checksums what passes through it.
struct Summing<W> {
    inner: W,
    crc: crc32fast::Hasher,
    len: u64,
}

impl<W: Write> Write for Summing<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.crc.update(&buf[..n]);
        self.len += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// Writes a checkpoint to `path` atomically: the header, then the state `save` writes, into a temporary file beside
/// `path`, flushed to disk and renamed over it. Returns the bytes written.
pub(crate) fn write(
    path: &Path,
    header: &CheckpointHeader,
    save: impl FnOnce(&mut dyn Write) -> Result<(), postcard::Error>,
) -> Result<u64, String> {
    let fail = |what: &str, e: &dyn std::fmt::Display| format!("{}: cannot {what}: {e}", path.display());
    let name = path.file_name().map_or_else(|| "checkpoint".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let file = std::fs::File::create(&tmp).map_err(|e| fail("create the checkpoint", &e))?;
        let mut w =
            Summing { inner: io::BufWriter::with_capacity(1 << 20, file), crc: crc32fast::Hasher::new(), len: 0 };
        let head = postcard::to_stdvec(header).map_err(|e| fail("encode the checkpoint", &e))?;
        let write_err = |e: io::Error| fail("write the checkpoint", &e);
        w.write_all(&MAGIC).map_err(write_err)?;
        w.write_all(&CHECKPOINT_FORMAT.to_le_bytes()).map_err(write_err)?;
        w.write_all(&(head.len() as u64).to_le_bytes()).map_err(write_err)?;
        w.write_all(&head).map_err(write_err)?;
        save(&mut w).map_err(|e| fail("write the checkpoint", &e))?;
        let (len, crc) = (w.len, w.crc.clone().finalize());
        let mut inner = w.inner;
        inner.write_all(&len.to_le_bytes()).map_err(write_err)?;
        inner.write_all(&crc.to_le_bytes()).map_err(write_err)?;
        let file = inner.into_inner().map_err(|e| fail("write the checkpoint", &e.error().to_string()))?;
        file.sync_all().map_err(|e| fail("flush the checkpoint to disk", &e))?;
        std::fs::rename(&tmp, path).map_err(|e| fail("move the checkpoint into place", &e))?;
        // The rename is durable once the directory is flushed too; where a directory cannot be opened, the file
        // is still whole, only perhaps under its old name after a crash.
        if let Some(dir) = path.parent().map(|d| if d.as_os_str().is_empty() { Path::new(".") } else { d }) {
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(len + TRAILER as u64)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Encodes `value` into `out`, for an integrator's [`crate::Progressive::save_state`].
pub(crate) fn encode<T: Serialize + ?Sized>(out: &mut dyn Write, value: &T) -> Result<(), postcard::Error> {
    postcard::to_io(value, out).map(|_| ())
}

/// Decodes an integrator's state, saying what was malformed.
pub(crate) fn decode<'a, T: Deserialize<'a>>(state: &'a [u8]) -> Result<T, String> {
    postcard::from_bytes(state).map_err(|e| format!("the checkpoint's state is malformed: {e}"))
}

/// Every option that decides the image of a render of `scene`, in words: two renders with the same fingerprint
/// and the same scene make the same pass of the same index. The thread count, budgets, outputs and snapshots are
/// left out, and so is the first pass (the header's ranges say which passes were made), and the ray-tracing
/// backend, which the caller's [`crate::RenderOptions::scene_id`] may name.
pub fn fingerprint(scene: &caustic_scene::Scene, options: &crate::RenderOptions) -> String {
    let c = &scene.camera;
    let integrator = options.integrator.resolve(scene);
    let transport = options.transport.resolve(scene);
    let strategy = options.bdpt_strategy.map_or_else(String::new, |s| format!(", bdpt strategy {s:?}"));
    format!(
        "integrator {}, transport {}, seed {}, max depth {}, error estimate {}, camera {}x{} aperture {:?} focus {:?}, photon mapping {:?}{strategy}",
        integrator.name(),
        transport.name(),
        options.seed,
        options.max_depth,
        options.error_estimate,
        c.width,
        c.height,
        c.aperture_radius,
        c.focus_distance,
        options.photon_mapping
    )
}
