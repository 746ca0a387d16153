//! The eye pass: placeholder until the measurement points are written.
#[derive(Clone, Debug, Default)]
pub struct MeasurementPoints;
#[derive(Clone, Debug, Default)]
pub struct EyePassStats;
pub fn trace_measurement_points() {}
