//! The photon pass.
#[derive(Clone, Debug, Default)]
pub struct PhotonTracer;
#[derive(Clone, Debug, Default)]
pub struct PhotonPassStats;
pub fn trace_photons() {}
