//! The rule that sizes the passes of a time-budgeted render: a fixed ramp of photons per pass, a linear model of a
//! pass's cost, and the trimming of the last pass to the time left. Unit tests of the rule, not timed tests.

use caustic_render::{fit_pass, ramp_photons, PassModel};

#[test]
fn the_ramp_doubles_from_a_sixteenth_to_a_full_pass_and_stays_there() {
    let full = 1_000_000;
    let passes: Vec<u64> = (0..7).map(|k| ramp_photons(k, full)).collect();
    assert_eq!(passes, [62_500, 125_000, 250_000, 500_000, 1_000_000, 1_000_000, 1_000_000]);
    // Tiny passes never reach zero photons, and never exceed the full pass.
    assert_eq!((0..6).map(|k| ramp_photons(k, 3)).collect::<Vec<_>>(), [1, 1, 1, 1, 3, 3]);
    assert_eq!(ramp_photons(u64::MAX, 7), 7);
}

#[test]
fn the_model_is_the_line_through_the_last_two_pass_sizes() {
    let mut model = PassModel::default();
    assert_eq!(model.coefficients(), None);
    assert_eq!(model.predict(1000), 0.0);
    // One pass: proportional.
    model.add(1000, 0.5);
    assert_eq!(model.coefficients(), Some((0.0, 0.5 / 1000.0)));
    // A pass of another size: 0.2 s fixed and 0.3 ms a photon.
    model.add(2000, 0.8);
    let (a, b) = model.coefficients().unwrap();
    assert!((a - 0.2).abs() < 1e-12 && (b - 3e-4).abs() < 1e-15, "{a} {b}");
    // More passes of the same size keep the other size as the second point.
    model.add(2000, 0.8);
    assert!((model.predict(4000) - 1.4).abs() < 1e-12);
    // A faster larger pass would mean a negative fixed part: proportional to the last pass instead.
    model.add(4000, 0.6);
    assert_eq!(model.coefficients(), Some((0.0, 0.6 / 4000.0)));
}

#[test]
fn a_pass_is_trimmed_to_the_time_left_and_skipped_when_too_little_is_left() {
    let full = 1_000_000;
    let mut model = PassModel::default();
    // Before any pass the planned size runs, whatever the budget.
    assert_eq!(fit_pass(&model, full / 16, full, 0.0), Some(full / 16));
    model.add(250_000, 0.45);
    model.add(500_000, 0.7);
    // 0.2 s fixed, 1 us a photon: a full pass needs 1.2 s.
    assert_eq!(fit_pass(&model, full, full, 1.3), Some(full));
    assert_eq!(fit_pass(&model, full, full, 1.2 + 1e-9), Some(full));
    // 0.7 s leave room for 500,000 photons (the floor rounds down).
    let trimmed = fit_pass(&model, full, full, 0.7).unwrap();
    assert!((499_999..=500_000).contains(&trimmed), "{trimmed}");
    // The smallest pass is a 64th of a full one; below that, no pass.
    assert!(fit_pass(&model, full, full, 0.2 + 1e-6 * 15_625.0 + 1e-9).is_some());
    assert_eq!(fit_pass(&model, full, full, 0.2 + 1e-6 * 15_000.0), None);
    assert_eq!(fit_pass(&model, full, full, -1.0), None);
}

#[test]
fn the_forecast_extends_the_fall_of_the_error_to_the_target() {
    use caustic_render::forecast_seconds;
    // Error falling as 1 / t: from 0.01 at 10 s, 0.001 comes at 100 s, 90 s after the last estimate.
    let history: Vec<(f64, f64)> = (1..=10).map(|k| (k as f64, 0.1 / k as f64)).collect();
    let f = forecast_seconds(&history, 0.001).unwrap();
    assert!((f - 90.0).abs() < 1e-6, "{f}");
    // Reached already: no time left.
    assert_eq!(forecast_seconds(&history, 0.05), Some(0.0));
    // An error that does not fall, or too few estimates, gives no forecast.
    let flat: Vec<(f64, f64)> = (1..=10).map(|k| (k as f64, 0.01)).collect();
    assert_eq!(forecast_seconds(&flat, 0.001), None);
    assert_eq!(forecast_seconds(&history[..2], 0.001), None);
    // A noisy fall still gives a finite, positive forecast of the right size.
    let noisy: Vec<(f64, f64)> =
        (1..=20).map(|k| (k as f64, 0.1 / k as f64 * if k % 2 == 0 { 1.2 } else { 0.8 })).collect();
    let f = forecast_seconds(&noisy, 0.001).unwrap();
    assert!(f > 40.0 && f < 200.0, "{f}");
}
