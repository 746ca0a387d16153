use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Caustic: a progressive photon mapping renderer for scenes full of
/// caustics, glass and mirrors.
#[derive(Parser, Debug)]
#[command(name = "caustic", version, args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub render: Box<RenderArgs>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene (the built-in default scene when none is given).
    Render(Box<RenderArgs>),
    /// Print what a scene contains and which effects it calls for, or what a checkpoint holds.
    Info(InfoArgs),
    /// Continue a render from its checkpoint (`render --checkpoint PATH`): the same scene, options and outputs;
    /// the image is the one an uninterrupted render of the same passes makes, bit for bit.
    Resume(ResumeArgs),
    /// Join checkpoints of slices of a pppm, pt, bdpt or vcm render into the image one render of all their passes makes,
    /// bit for bit.
    Merge(MergeArgs),
}

#[derive(Args, Debug)]
pub struct ResumeArgs {
    /// The checkpoint to continue; it is updated as the render goes on.
    pub checkpoint: PathBuf,
    /// Passes in all, those of the checkpoint included. Any of --passes, --time and --target-error replaces the
    /// budget of the original render; without them it is kept, and an original --time counts the seconds
    /// already rendered.
    #[arg(long, value_parser = parse_count, allow_negative_numbers = true)]
    pub passes: Option<u64>,
    /// Seconds for this process, from its start.
    #[arg(long, allow_negative_numbers = true)]
    pub time: Option<f64>,
    /// Stop when the estimated relMSE falls to E (the original render must have estimated its error).
    #[arg(long, value_name = "E", allow_negative_numbers = true)]
    pub target_error: Option<f64>,
    /// Seconds between checkpoints (default: the original render's).
    #[arg(long, value_name = "SECS", allow_negative_numbers = true)]
    pub checkpoint_every: Option<f64>,
    /// Output images instead of the original render's. May be repeated.
    #[arg(short, long)]
    pub output: Vec<PathBuf>,
    /// Write a JSON summary here instead of where the original render did.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Worker threads (0: every core); the image does not depend on it.
    #[arg(long, allow_negative_numbers = true)]
    pub threads: Option<usize>,
    /// No progress bar or summary.
    #[arg(short, long)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Checkpoints of slices of one pppm, pt, bdpt or vcm render (`render --passes A..B --checkpoint PART`): the same scene
    /// and options, disjoint passes. Merged checkpoints can be merged again.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// Output image; .exr or .png. May be repeated.
    #[arg(short, long, required = true)]
    pub output: Vec<PathBuf>,
    /// Also write the merged checkpoint here, to merge again or to resume (when its passes have no gap).
    #[arg(long, value_name = "PATH")]
    pub checkpoint: Option<PathBuf>,
    /// Merge even when passes are missing between the slices (they are named), for an image of the passes so far.
    #[arg(long)]
    pub partial: bool,
    /// Write a JSON summary here.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Worker threads for the eye pass and the image (0: every core).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub threads: usize,
    /// No summary.
    #[arg(short, long)]
    pub quiet: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub enum LightUnitsArg {
    /// glTF punctual lights are photometric (candela, lux) and converted at 683 lm/W.
    #[default]
    Photometric,
    /// glTF punctual light intensities are taken as radiometric (W/sr, W/m^2).
    Raw,
}

impl From<LightUnitsArg> for caustic_scene::LightUnits {
    fn from(a: LightUnitsArg) -> Self {
        match a {
            LightUnitsArg::Photometric => caustic_scene::LightUnits::Photometric,
            LightUnitsArg::Raw => caustic_scene::LightUnits::Raw,
        }
    }
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Scene file (.toml, .gltf, .glb, .obj), or a checkpoint (what render it holds and how far it got); the
    /// built-in scene when omitted.
    pub scene: Option<PathBuf>,
    /// An environment light: an equirectangular image (.exr, .hdr, .png, .jpg) or a constant radiance (one
    /// number or R,G,B); it replaces the scene file's.
    #[arg(long, value_name = "FILE|R,G,B")]
    pub environment: Option<String>,
    /// Turns the environment image about +Y, counter-clockwise seen from above, in degrees.
    #[arg(long, value_name = "DEG", default_value_t = 0.0, allow_negative_numbers = true)]
    pub environment_rotate: f32,
    /// Multiplies the environment's radiance.
    #[arg(long, value_name = "K", default_value_t = 1.0, allow_negative_numbers = true)]
    pub environment_strength: f32,
    /// How glTF punctual light intensities are read.
    #[arg(long, value_enum, default_value_t = LightUnitsArg::Photometric)]
    pub light_units: LightUnitsArg,
    /// Decoded texture memory allowed, in MiB; past it the largest images are halved until the textures fit.
    #[arg(long, value_name = "MIB", default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..=1 << 20))]
    pub texture_memory: u64,
}

/// The options of a render; a checkpoint keeps them (as JSON) for `caustic resume`.
#[derive(Args, Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RenderArgs {
    /// Scene file (.toml, .gltf, .glb, .obj); the built-in scene when omitted.
    pub scene: Option<PathBuf>,
    /// Output image; .exr is linear float, .png tone-mapped sRGB. May be repeated.
    /// Default: caustic.exr and caustic.png.
    #[arg(short, long)]
    pub output: Vec<PathBuf>,
    /// Light transport algorithm: auto (ppm, or sppm when the scene has a
    /// glossy or dispersive material or the camera an aperture; `caustic info` says which
    /// and why), ppm (progressive photon mapping), sppm (stochastic PPM: a
    /// new camera sample per pixel every pass, for glossy surfaces, depth of
    /// field and anti-aliasing), pppm (probabilistic PPM), pm (photon
    /// mapping, memory-capped), pt (path tracing), bdpt (bidirectional path
    /// tracing: every connection strategy with MIS, light tracing included),
    /// vcm (vertex connection and merging: bdpt plus photon merging at every
    /// camera vertex, the radius shrinking by --alpha), mlt (Metropolis light
    /// transport in primary sample space over bdpt's strategies, multiplexed).
    #[arg(long, default_value = "auto")]
    pub integrator: String,
    /// What photons and sppm camera paths carry: auto (spectral when a
    /// material disperses; `caustic info` says which), rgb (glass at its
    /// d-line index), spectral (one wavelength per path through glass).
    #[arg(long, default_value = "auto")]
    pub transport: String,
    /// Number of passes (pt: samples per pixel; ppm, sppm, pppm: photon passes;
    /// bdpt, vcm: a path pair per pixel; mlt: a mutation per pixel).
    /// Accepts 1e3, 4k, 1M. Default: 32 photon passes, 256 for pt, 64 for bdpt, vcm and mlt.
    /// A range A..B renders passes A to B-1 alone (as --first-pass A --passes B-A): with --checkpoint, a slice
    /// of a pppm, pt, bdpt or vcm render that `caustic merge` joins to others.
    #[arg(long, value_parser = parse_passes, value_name = "N|A..B", allow_negative_numbers = true)]
    pub passes: Option<PassesArg>,
    /// Index of the first pass: renders of disjoint pass ranges are
    /// independent: pppm, pt, bdpt and vcm renders of ranges merge (`caustic merge`).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub first_pass: u64,
    /// Finish within this many seconds of the start, loading and writing the
    /// outputs included: ppm grows its first passes from a sixteenth of
    /// --photons and trims its last to the time left; other integrators start
    /// a pass only if one as long as the last would end in time. The outputs
    /// are written after the first pass and again every tenth of the budget.
    #[arg(long, allow_negative_numbers = true)]
    pub time: Option<f64>,
    /// Image size, overriding the scene's.
    #[arg(long, value_parser = parse_resolution, value_name = "WxH")]
    pub resolution: Option<(u32, u32)>,
    /// Lens radius in scene units, overriding the scene's (0: pinhole).
    #[arg(long, allow_negative_numbers = true)]
    pub aperture: Option<f32>,
    /// Distance of the plane in focus along the view direction, overriding the scene's.
    #[arg(long, value_name = "DISTANCE", allow_negative_numbers = true)]
    pub focus: Option<f32>,
    /// Random seed; the same seed and options give the same image at any thread count.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub seed: u64,
    /// Worker threads, for the BVH build and the writes of the outputs as for the passes (0: every core).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub threads: usize,
    /// Measurement points (camera samples) per pixel for ppm, pppm and pm
    /// (sppm takes one new camera sample per pixel every pass).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=1024), allow_negative_numbers = true)]
    pub spp: u32,
    /// Photons per pass (ppm, sppm, pppm), or in all (pm). Accepts 1e6, 200k.
    #[arg(long, value_parser = parse_count, allow_negative_numbers = true)]
    pub photons: Option<u64>,
    /// Fraction of new photons kept per pass (PPM's alpha), in (0, 1).
    #[arg(long, default_value_t = 0.7, allow_negative_numbers = true)]
    pub alpha: f64,
    /// Initial gather radius in scene units, the same for every point
    /// (default: chosen per point by --radius-rule).
    #[arg(long, allow_negative_numbers = true)]
    pub radius: Option<f64>,
    /// How ppm chooses each point's initial radius: density (from the photon
    /// density the first pass finds around the point, the radius that holds
    /// 512 photons of a full pass, within 1/4 to 2 times the footprint rule's)
    /// or footprint (two pixel footprints at the point, within [1e-5, 0.02]
    /// of the scene radius; what sppm, pppm and pm always use).
    #[arg(long, default_value = "density")]
    pub radius_rule: String,
    /// Whether ppm, pppm and pm merge the measurement points of a pixel's
    /// camera samples that land on one patch of surface (within 1.5 pixel
    /// footprints, normals within 8 degrees) into one: on (the default) or
    /// off. Merged, the gather serves a quarter to a half as many points, at
    /// some noise per pass where the radius is small; with the default 8
    /// samples per pixel it reached 0.5 to 0.9 times the error of 4 unmerged
    /// samples in 60 s on every reference scene (docs/convergence-merge.md).
    #[arg(long, default_value = "on")]
    pub merge_samples: String,
    /// Factor on the automatic initial radius, for either rule and every
    /// photon-mapping integrator.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub radius_scale: f64,
    /// Memory for the pm photon map in bytes (accepts 512M, 1G; binary units).
    #[arg(long, value_parser = parse_bytes, default_value = "1G")]
    pub max_photon_memory: u64,
    /// Longest path in bounces.
    #[arg(long, default_value_t = 64, allow_negative_numbers = true)]
    pub max_depth: u32,
    /// Write a JSON summary of the render here.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Estimate the error of the image without a reference and write it here
    /// (EXR; layers bias, stddev, error = |bias| + stddev, and bound at
    /// --confidence, in the image's units).
    #[arg(long, value_name = "PATH.exr")]
    pub error_output: Option<PathBuf>,
    /// Stop when the estimated relMSE of the image (the regression suite's
    /// measure) falls to E, after at least 4 passes; with --time or --passes,
    /// whichever comes first. Without them the render runs until it does.
    #[arg(long, value_name = "E", allow_negative_numbers = true)]
    pub target_error: Option<f64>,
    /// Probability that a pixel's error stays below the `bound` layer of
    /// --error-output, in (0, 1).
    #[arg(long, default_value_t = 0.9, allow_negative_numbers = true)]
    pub confidence: f64,
    /// Write a numbered EXR every N passes.
    #[arg(long, value_parser = parse_count, value_name = "N", allow_negative_numbers = true)]
    pub snapshot_every: Option<u64>,
    /// Path prefix of the snapshots (default: the first output without its extension).
    #[arg(long)]
    pub snapshot_prefix: Option<PathBuf>,
    /// Keep the render's whole state in this file, written atomically every --checkpoint-every seconds and after
    /// the last pass; `caustic resume PATH` continues it. An existing file is not overwritten: resume it or
    /// remove it.
    #[arg(long, value_name = "PATH")]
    pub checkpoint: Option<PathBuf>,
    /// Seconds between checkpoints (0: after every pass).
    #[arg(long, value_name = "SECS", default_value_t = 60.0, allow_negative_numbers = true)]
    pub checkpoint_every: f64,
    /// Exposure of the PNG in stops.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub exposure: f32,
    /// How glTF punctual light intensities are read.
    #[arg(long, value_enum, default_value_t = LightUnitsArg::Photometric)]
    pub light_units: LightUnitsArg,
    #[serde(default = "default_texture_memory")]
    /// Decoded texture memory allowed, in MiB; past it the largest images are halved until the textures fit.
    #[arg(long, value_name = "MIB", default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..=1 << 20))]
    pub texture_memory: u64,
    /// Ray-tracing backend: obvhs (the compressed wide BVH), obvhs-bvh2 (its binary tree), or embree
    /// (builds with the `embree` feature).
    #[arg(long, default_value = "obvhs")]
    pub accel: String,
    #[serde(default)]
    /// An environment light: an equirectangular image (.exr, .hdr, .png, .jpg) or a constant radiance (one
    /// number or R,G,B); it replaces the scene file's.
    #[arg(long, value_name = "FILE|R,G,B")]
    pub environment: Option<String>,
    /// Turns the environment image about +Y, counter-clockwise seen from above, in degrees.
    #[serde(default)]
    #[arg(long, value_name = "DEG", default_value_t = 0.0, allow_negative_numbers = true)]
    pub environment_rotate: f32,
    /// Multiplies the environment's radiance.
    #[serde(default = "one")]
    #[arg(long, value_name = "K", default_value_t = 1.0, allow_negative_numbers = true)]
    pub environment_strength: f32,

    /// No progress bar or summary.
    #[arg(short, long)]
    pub quiet: bool,
}

/// `--passes N` or `--passes A..B`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PassesArg {
    /// The first pass of a range.
    pub start: Option<u64>,
    /// The number of passes, or the end of a range (exclusive).
    pub end: u64,
}

/// Parses `--passes`: a count, or a range `A..B` of pass indices (A may be 0).
pub fn parse_passes(s: &str) -> Result<PassesArg, String> {
    let Some((a, b)) = s.split_once("..") else { return parse_count(s).map(|end| PassesArg { start: None, end }) };
    let start = if a.trim() == "0" { 0 } else { parse_count(a)? };
    let end = parse_count(b)?;
    if end <= start {
        return Err(format!("`{s}`: a range of passes A..B needs B greater than A"));
    }
    Ok(PassesArg { start: Some(start), end })
}

/// Parses counts such as `1000`, `1e6`, `4k`, `2.5M`, `1G`.
pub fn parse_count(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (num, mul) = match t.chars().last() {
        Some('k' | 'K') => (&t[..t.len() - 1], 1e3),
        Some('m' | 'M') => (&t[..t.len() - 1], 1e6),
        Some('g' | 'G') => (&t[..t.len() - 1], 1e9),
        _ => (t, 1.0),
    };
    let v: f64 = num.parse().map_err(|_| format!("`{s}` is not a count (examples: 1000, 1e6, 4k, 2.5M)"))?;
    let v = v * mul;
    if !(v.is_finite() && v >= 1.0 && v <= u64::MAX as f64 && v.fract() == 0.0) {
        return Err(format!("`{s}` must be a positive whole number"));
    }
    Ok(v as u64)
}

/// Parses a byte size: `1073741824`, `512M`, `1G` (binary units: 1G = 2^30).
pub fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim().trim_end_matches(['B', 'b']).trim_end_matches('i');
    let (num, mul) = match t.chars().last() {
        Some('k' | 'K') => (&t[..t.len() - 1], 1u64 << 10),
        Some('m' | 'M') => (&t[..t.len() - 1], 1 << 20),
        Some('g' | 'G') => (&t[..t.len() - 1], 1 << 30),
        Some('t' | 'T') => (&t[..t.len() - 1], 1 << 40),
        _ => (t, 1),
    };
    let v: f64 = num.parse().map_err(|_| format!("`{s}` is not a size (examples: 512M, 1G)"))?;
    let bytes = v * mul as f64;
    if !(bytes.is_finite() && (1024.0..1.8e19).contains(&bytes)) {
        return Err(format!("`{s}` must be at least 1K"));
    }
    Ok(bytes as u64)
}

fn parse_resolution(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT (e.g. 640x480)"))?;
    let parse = |v: &str| v.trim().parse::<u32>().ok().filter(|&n| (1..=65536).contains(&n));
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(format!("`{s}`: width and height must be whole numbers from 1 to 65536")),
    }
}

fn one() -> f32 {
    1.0
}

/// The environment that `--environment`, `--environment-rotate` and `--environment-strength` describe: a colour
/// when the value is one number or three separated by commas, else a file.
pub fn environment_source(value: Option<&str>, rotate: f32, strength: f32) -> Option<caustic_scene::EnvironmentSource> {
    let value = value?;
    let numbers: Option<Vec<f32>> = value.split(',').map(|v| v.trim().parse::<f32>().ok()).collect();
    let kind = match numbers.as_deref() {
        Some([g]) => caustic_scene::EnvironmentKind::Constant(caustic_math::Rgb::splat(*g)),
        Some([r, g, b]) => caustic_scene::EnvironmentKind::Constant(caustic_math::Rgb::new(*r, *g, *b)),
        _ => caustic_scene::EnvironmentKind::File(PathBuf::from(value)),
    };
    Some(caustic_scene::EnvironmentSource { kind, strength, rotation_degrees: rotate })
}

fn default_texture_memory() -> u64 {
    1024
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_accept_scientific_and_suffixed_forms() {
        assert_eq!(parse_count("1000"), Ok(1000));
        assert_eq!(parse_count("1e6"), Ok(1_000_000));
        assert_eq!(parse_count("1M"), Ok(1_000_000));
        assert_eq!(parse_count("2.5k"), Ok(2500));
        assert_eq!(parse_count("1G"), Ok(1_000_000_000));
        assert!(parse_count("0").is_err());
        assert!(parse_count("1.5").is_err());
        assert!(parse_count("x").is_err());
        assert!(parse_count("nan").is_err());
    }

    #[test]
    fn sizes_use_binary_units() {
        assert_eq!(parse_bytes("1G"), Ok(1 << 30));
        assert_eq!(parse_bytes("512MiB"), Ok(512 << 20));
        assert!(parse_bytes("0").is_err());
    }

    #[test]
    fn resolutions_parse() {
        assert_eq!(parse_resolution("640x480"), Ok((640, 480)));
        assert!(parse_resolution("640").is_err());
        assert!(parse_resolution("0x10").is_err());
    }
}
