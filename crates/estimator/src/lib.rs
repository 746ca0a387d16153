//! The density-estimation core of Caustic's progressive photon mapping.
//!
//! This crate never sees a ray: it receives measurement points (centre, normal, current radius) and the photons of a
//! pass, and turns them into radiance estimates.
//! It is split into three parts:
//!
//! - [`ProgressiveStats`] stores N, R^2 and tau per measurement point and applies the progressive update of
//!   Hachisuka et al. 2008, N' = N + alpha M, R'^2 = R^2 (N + alpha M) / (N + M), tau' = (tau + Phi) R'^2 / R^2, and
//!   the estimate L = tau / (pi R^2 N_emitted).
//! - [`Gatherer`] finds, for one pass, the photons each point accepts and sums their flux, deterministically and in
//!   parallel: it sorts the pass's photons along a Morton curve once, and every point scans the runs of the at most
//!   eight grid cells its gather box overlaps. Its result is bit-identical for any number of threads.
//! - [`pppm_radius2`] and [`PppmSchedule`] give the global radius schedule of probabilistic PPM (Knaus and Zwicker
//!   2011), and [`pppm_pass_radiance`] its per-pass estimate.
//!
//! - [`PassSeries`] estimates, per pixel and without a reference, the bias and the noise of a progressive estimate
//!   from its passes (`docs/photon-mapping.md`, "Error estimates").
//!
//! A render loop builds the measurement points once, then per pass traces photons and calls
//! [`Gatherer::accumulate_pass`] (or [`Gatherer::gather`] and [`ProgressiveStats::update_all`] separately); the image is [`ProgressiveStats::radiance`] with the total number of photons emitted so far.
//! All buffers are reused from pass to pass, so the steady state does not allocate.

mod error;
mod gather;
mod grid;
mod pppm;
mod stats;

pub use error::{
    expected_trimmed_mean, normal_quantile, student_t_quantile, PassSample, PassSeries, PixelError, SeriesChunk,
    T_EXPANSION_DOF,
};
pub use gather::{accepts, Gatherer, Photon, MIN_NORMAL_COSINE, PHOTON_CHUNK};
pub use grid::PointGrid;
pub use pppm::{pppm_pass_radiance, pppm_radius2, PppmSchedule};
pub use stats::{update_point, ProgressiveStats};
