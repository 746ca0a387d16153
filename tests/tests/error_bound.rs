//! The per-pixel error bound of `--error-output` covers the error as often as its confidence says, when the
//! variances it combines are themselves estimated from few samples.

use caustic_render::ErrorImage;
use caustic_sampling::PathRng;

/// A standard normal deviate by Box-Muller.
fn normal(rng: &mut PathRng) -> f64 {
    let (u, v) = (1.0 - rng.next_f64(), rng.next_f64());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// Per pixel the mean of `samples` normal camera samples (true value 0, standard deviation 1) plus a pass noise
/// of standard deviation `noise_sd` whose variance is estimated from `noise_dof` degrees of freedom (its scaled
/// chi-square), as the render estimates both; returns the fraction of pixel channels whose error stays below the
/// bound at `confidence`.
fn coverage(pixels: usize, samples: usize, noise_sd: f64, noise_dof: usize, confidence: f64) -> f64 {
    let mut e = ErrorImage::zero(pixels as u32, 1);
    e.noise_dof = noise_dof as f64;
    e.sampling_dof = (samples - 1) as f64;
    let mut errors = vec![[0.0f64; 3]; pixels];
    for i in 0..pixels {
        let mut rng = PathRng::new(0xb0_0d, 0, i as u64);
        for c in 0..3 {
            let y: Vec<f64> = (0..samples).map(|_| normal(&mut rng)).collect();
            let k = samples as f64;
            let mean = y.iter().sum::<f64>() / k;
            let s2 = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (k - 1.0);
            let noise = noise_sd * normal(&mut rng);
            let chi2: f64 = (0..noise_dof).map(|_| normal(&mut rng).powi(2)).sum();
            let noise_var = noise_sd * noise_sd * chi2 / noise_dof as f64;
            errors[i][c] = mean + noise;
            e.sampling_variance[i][c] = (s2 / k) as f32;
            e.variance[i][c] = (s2 / k + noise_var) as f32;
        }
    }
    let bound = e.bound(confidence);
    let held = (0..pixels)
        .map(|i| {
            let b = bound[i].to_array();
            (0..3).filter(|&c| errors[i][c].abs() <= b[c] as f64).count()
        })
        .sum::<usize>();
    held as f64 / (3 * pixels) as f64
}

/// The tolerance of a coverage measured over `n` channels: four standard errors of a binomial proportion.
fn tolerance(confidence: f64, n: usize) -> f64 {
    4.0 * (confidence * (1.0 - confidence) / n as f64).sqrt()
}

#[test]
fn the_bound_holds_as_often_as_stated_with_four_camera_samples() {
    // Four samples give the spread 3 degrees of freedom: with the normal quantile the 90% bound would hold in
    // about 80% of channels; Student's t holds in 90%.
    let pixels = 20_000;
    for confidence in [0.9, 0.99] {
        let held = coverage(pixels, 4, 0.0, 1, confidence);
        assert!((held - confidence).abs() <= tolerance(confidence, 3 * pixels), "{confidence}: held in {held}");
    }
}

#[test]
fn the_bound_holds_for_pass_noise_and_camera_samples_together() {
    // Equal parts estimated from 3 and 8 degrees of freedom, combined by Welch and Satterthwaite's degrees of
    // freedom.
    let pixels = 20_000;
    let held = coverage(pixels, 4, 0.5, 8, 0.9);
    assert!((held - 0.9).abs() <= tolerance(0.9, 3 * pixels), "held in {held}");
}
