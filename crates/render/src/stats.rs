use serde::Serialize;

/// What a render did, written by `--stats` as JSON.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RenderStats {
    pub integrator: String,
    pub passes: u64,
    pub seconds: f64,
    /// Seconds from the start of the budget (the process, for `caustic`) to
    /// the first pass: loading, BVH build and the eye pass.
    pub setup_seconds: f64,
    pub photons_emitted: u64,
    pub paths_traced: u64,
    pub peak_rss_bytes: u64,
    pub pass_seconds: Vec<f64>,
    /// Samples or photons dropped because a NaN or infinity arose in them.
    pub nonfinite_samples: u64,
    pub width: u32,
    pub height: u32,
    pub seed: u64,
    pub threads: usize,
    /// With an error estimate, per pass the estimated relMSE of the image
    /// (`null` before the estimate has passes enough).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub estimated_relmse: Vec<Option<f64>>,
    /// Integrator-specific figures (measurement points, radii, ...).
    #[serde(skip_serializing_if = "serde_json::Map::is_empty")]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// Peak resident set size of this process in bytes (Linux `VmHWM`), or 0
/// where the kernel does not report it.
pub fn peak_rss_bytes() -> u64 {
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else { return 0 };
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}
