//! Metropolis light transport in primary sample space (Kelemen et al. 2002) over the bidirectional sampler,
//! multiplexed over path lengths and connection strategies (Hachisuka, Kaplanyan and Dachsbacher 2014).
//!
//! A state of a chain is a vector of uniform numbers in [0, 1). Its third stream picks a path length k (from a
//! distribution fitted to the bootstrap) and one of bdpt's strategies for that length; its first stream drives the
//! camera subpath (the raster point over the whole image first), its second the light subpath. The state's
//! contribution is that one strategy's MIS-weighted value, divided by the probabilities of picking its length and
//! strategy, and multiplied by the image's area in pixels (the raster point is uniform over the image): its mean
//! over uniform states is the sum of every pixel's value. Its luminance is the target density of the chains.
//!
//! Mutations are large steps (every number drawn afresh, with probability [`LARGE_STEP`]) and small steps (every
//! number moved by a normal of deviation [`SIGMA`], wrapped into [0, 1)), both symmetric, accepted with
//! probability min(1, y'/y). Each step deposits the proposal with weight a and the current state with weight 1 - a
//! (the expected-value estimator), each as its contribution over its luminance. The image is the deposits times
//! b / M, M the steps so far and b the normalisation, the mean luminance over uniform states: estimated by the
//! bootstrap and then by every large step's proposal, so that it keeps converging with the image.
//!
//! The bootstrap (the first pass) draws states in two stages: path lengths from a prior (1 / k), to fit the
//! distribution of lengths to where the luminance is, then states under that distribution, from which the chains start, each
//! drawn in proportion to luminance (systematic resampling), so the chains begin in their stationary distribution.
//! A pass moves every chain the same number of steps; chain `c` in pass `p` draws its mutations from the stream
//! `(seed, p, c)` and adds its deposits to exact film sums, so the image is the same at any thread count.

use crate::bdpt::{CameraModel, LightVertex, PathWork};
use crate::film::ExactSum;
use caustic_math::{Rgb, Vec2};
use caustic_sampling::{PathRng, Sampler};
use caustic_scene::Scene;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// Probability of a large step.
const LARGE_STEP: f32 = 0.3;
/// Standard deviation of a small step in each primary number.
const SIGMA: f64 = 0.01;
/// Share of the path-length distribution kept at the prior's (1 / k), so that a length the bootstrap found dark is
/// still proposed, and a state of it found later weighs at most 1 / LENGTH_FLOOR times what it would under the
/// prior.
const LENGTH_FLOOR: f64 = 0.2;
/// The pass index of the bootstrap's streams (no pass of a render reaches it).
const BOOTSTRAP_PASS: u64 = u64::MAX;
/// Streams of a state: the camera subpath, the light subpath, and the choice of length and strategy.
const STREAMS: usize = 3;
const CAMERA: usize = 0;
const LIGHT: usize = 1;
const CHOICE: usize = 2;
/// The largest f32 below 1.
const BELOW_ONE: f32 = 1.0 - f32::EPSILON / 2.0;

/// One primary number: its value, the step at which it was last changed, and both before the current step.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct Coord {
    value: f32,
    modified: u64,
    backup_value: f32,
    backup_modified: u64,
}

/// A chain's state: its primary numbers, changed lazily, each when a path first reads it in a step (a number a
/// path did not read in the steps since the last large step is moved by the small steps it missed at once: their
/// normals sum to one of deviation SIGMA sqrt(n)).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct PrimarySamples {
    x: Vec<Coord>,
    step: u64,
    last_large: u64,
    large: bool,
}

impl PrimarySamples {
    /// A state whose every number is drawn afresh when read.
    fn fresh() -> Self {
        Self { x: Vec::new(), step: 0, last_large: 0, large: true }
    }

    fn start_step(&mut self, rng: &mut PathRng) {
        self.step += 1;
        self.large = rng.next_1d() < LARGE_STEP;
    }

    fn accept(&mut self) {
        if self.large {
            self.last_large = self.step;
        }
    }

    fn reject(&mut self) {
        for c in &mut self.x {
            if c.modified == self.step {
                c.value = c.backup_value;
                c.modified = c.backup_modified;
            }
        }
        self.step -= 1;
    }

    /// Number `index` for the current step.
    fn get(&mut self, index: usize, rng: &mut PathRng) -> f32 {
        while self.x.len() <= index {
            // A number no path has read yet: uniform, as if drawn at the last large step.
            let value = rng.next_1d();
            let m = self.last_large;
            self.x.push(Coord { value, modified: m, backup_value: value, backup_modified: m });
        }
        let (step, last_large, large) = (self.step, self.last_large, self.large);
        let c = &mut self.x[index];
        if c.modified == step {
            return c.value;
        }
        if c.modified < last_large {
            c.value = rng.next_1d();
            c.modified = last_large;
        }
        c.backup_value = c.value;
        c.backup_modified = c.modified;
        if large {
            c.value = rng.next_1d();
        } else {
            let n = (step - c.modified) as f64;
            let v = c.value as f64 + normal(rng) * SIGMA * n.sqrt();
            c.value = ((v - v.floor()) as f32).min(BELOW_ONE);
        }
        c.modified = step;
        c.value
    }
}

/// A standard normal number (Box and Muller).
fn normal(rng: &mut PathRng) -> f64 {
    let (u1, u2) = (rng.next_f64(), rng.next_f64());
    (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// One stream of a state, as a [`Sampler`] for the path code.
struct Stream<'a> {
    samples: &'a mut PrimarySamples,
    rng: &'a mut PathRng,
    stream: usize,
    next: usize,
}

impl Sampler for Stream<'_> {
    #[inline]
    fn next_1d(&mut self) -> f32 {
        let i = self.next * STREAMS + self.stream;
        self.next += 1;
        self.samples.get(i, self.rng)
    }
}

/// What a state contributes: the path length it picked, to which pixel, how much (already divided by the
/// probabilities of its choices), and the luminance the chains follow (zero for a state that contributes nothing).
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct Contribution {
    length: u32,
    pixel: u32,
    value: [f32; 3],
    y: f32,
}

impl Contribution {
    fn rgb(&self) -> Rgb {
        Rgb::new(self.value[0], self.value[1], self.value[2])
    }
}

/// The distribution of path lengths 1..=K that the third stream's first number picks from.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Lengths {
    /// cdf[k - 1] = P(length < k), with cdf[K] = 1.
    cdf: Vec<f64>,
}

impl Lengths {
    /// The prior: length k with probability proportional to 1 / k, so that the short paths, which most images
    /// are made of, are sampled often, and every length up to the longest still is.
    fn prior_weights(k: u32) -> Vec<f64> {
        (1..=k).map(|k| 1.0 / k as f64).collect()
    }

    fn from_weights(w: &[f64]) -> Self {
        let total: f64 = w.iter().sum();
        let mut cdf = Vec::with_capacity(w.len() + 1);
        let mut acc = 0.0;
        cdf.push(0.0);
        for &x in w {
            acc += x / total;
            cdf.push(acc);
        }
        *cdf.last_mut().expect("one length at least") = 1.0;
        Self { cdf }
    }

    /// The length that `u` picks, and its probability.
    fn pick(&self, u: f32) -> (u32, f64) {
        let u = u as f64;
        let k = self.cdf.partition_point(|&c| c <= u).clamp(1, self.cdf.len() - 1);
        (k as u32, self.cdf[k] - self.cdf[k - 1])
    }
}

/// The path code and what a state's evaluation needs.
struct Evaluator<'a> {
    scene: &'a Scene,
    cam: CameraModel,
    pixels: f32,
    max_segments: u32,
    lengths: &'a Lengths,
}

/// Buffers of one evaluating thread.
#[derive(Default)]
struct Scratch {
    vertices: Vec<LightVertex>,
    splats: Vec<(u32, Rgb)>,
}

impl Evaluator<'_> {
    /// The contribution of the state `samples` holds for the current step (its numbers moved as they are read).
    fn evaluate(
        &self,
        samples: &mut PrimarySamples,
        rng: &mut PathRng,
        scratch: &mut Scratch,
        nonfinite: &mut u64,
    ) -> Contribution {
        let mut choice = Stream { samples: &mut *samples, rng: &mut *rng, stream: CHOICE, next: 0 };
        let (u_length, u_strategy) = (choice.next_1d(), choice.next_1d());
        let (k, p_length) = self.lengths.pick(u_length);
        // A path of one segment is found only by the camera (s = 0); a longer one by k + 1 strategies.
        let strategies = if k == 1 { 1 } else { k + 1 };
        let s = ((u_strategy * strategies as f32) as u32).min(strategies - 1);
        let t = k + 1 - s;
        let nothing = Contribution { length: k, ..Contribution::default() };
        let work = PathWork {
            light_segments: s.saturating_sub(1),
            camera_segments: t.saturating_sub(1),
            roulette: false,
            only: Some(crate::BdptStrategy { s, t, weighted: true }),
            ..PathWork::bdpt(self.scene, self.cam, self.pixels, k.min(self.max_segments))
        };
        scratch.vertices.clear();
        scratch.splats.clear();
        if s >= 2 {
            let mut light = Stream { samples: &mut *samples, rng: &mut *rng, stream: LIGHT, next: 0 };
            work.light_path(&mut light, &mut scratch.vertices, &mut scratch.splats, nonfinite);
        }
        let scale = strategies as f64 * self.pixels as f64 / p_length;
        let (pixel, value) = if t == 1 {
            match scratch.splats.first() {
                Some(&(pixel, c)) => (pixel, c),
                None => return nothing,
            }
        } else {
            let mut camera = Stream { samples, rng, stream: CAMERA, next: 0 };
            let (w, h) = (self.scene.camera.width, self.scene.camera.height);
            let film = camera.next_2d() * Vec2::new(w as f32, h as f32);
            let l = work.camera_path(film, &mut camera, &scratch.vertices);
            let (x, y) = ((film.x as u32).min(w - 1), (film.y as u32).min(h - 1));
            (y * w + x, l)
        };
        let value = [value.r, value.g, value.b].map(|c| (c as f64 * scale) as f32);
        let rgb = Rgb::new(value[0], value[1], value[2]);
        if !rgb.is_valid() {
            *nonfinite += 1;
            return nothing;
        }
        let y = rgb.luminance();
        if !(y > 0.0 && y.is_finite()) {
            return nothing;
        }
        Contribution { length: k, pixel, value, y }
    }
}

/// One Markov chain: its state and that state's contribution.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Chain {
    samples: PrimarySamples,
    current: Contribution,
}

/// What the bootstrap found: the chains and the length distribution.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Bootstrap {
    chains: Vec<Chain>,
    lengths: Lengths,
}

/// What a pass of one chain did: its deposits (pixel, value), the luminance of its large steps' proposals and
/// their count, accepted steps, non-finite samples.
type ChainPass = (Vec<(u32, Rgb)>, f64, u64, u64, u64);

/// Primary-sample-space Metropolis as a progressive algorithm.
pub(crate) struct MltRender<'a> {
    scene: &'a Scene,
    film: crate::Film,
    seed: u64,
    max_segments: u32,
    boot: Option<Bootstrap>,
    counts: Counts,
}

/// What a render has counted so far.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct Counts {
    /// The normalisation's estimate: the luminance summed over every uniform state drawn (bootstrap states and
    /// large steps' proposals) and their number.
    y_sum: f64,
    y_count: u64,
    steps: u64,
    accepted: u64,
    passes: u64,
    nonfinite: u64,
}

/// Chains a render runs: one per 64 pixels, from 16 to 1024.
fn chain_count(pixels: u64) -> usize {
    (pixels / 64).clamp(16, 1024) as usize
}

/// States of each of the bootstrap's two stages.
fn bootstrap_states(pixels: u64) -> u64 {
    (pixels / 2).max(16_384)
}

impl<'a> MltRender<'a> {
    pub(crate) fn new(scene: &'a Scene, options: &crate::RenderOptions) -> Self {
        let c = &scene.camera;
        Self {
            scene,
            film: crate::Film::new(c.width, c.height),
            seed: options.seed,
            max_segments: options.max_depth.saturating_add(1),
            boot: None,
            counts: Counts::default(),
        }
    }

    fn pixels(&self) -> u64 {
        u64::from(self.film.width) * u64::from(self.film.height)
    }

    fn evaluator<'b>(&'b self, lengths: &'b Lengths) -> Evaluator<'b> {
        Evaluator {
            scene: self.scene,
            cam: CameraModel::new(&self.scene.camera),
            pixels: self.pixels() as f32,
            max_segments: self.max_segments,
            lengths,
        }
    }

    /// Luminances of `n` fresh states of stage `stage` under `lengths`, state `i` drawn from the stream
    /// `(seed, BOOTSTRAP_PASS, 2 i + stage)`; with their sum's non-finite samples.
    fn bootstrap_stage(&self, lengths: &Lengths, stage: u64, n: u64) -> (Vec<(u32, f32)>, u64) {
        let eval = self.evaluator(lengths);
        let seed = self.seed;
        let out: Vec<((u32, f32), u64)> = (0..n)
            .into_par_iter()
            .map_init(Scratch::default, |scratch, i| {
                let mut rng = PathRng::new(seed, BOOTSTRAP_PASS, 2 * i + stage);
                let mut samples = PrimarySamples::fresh();
                let mut nonfinite = 0;
                let c = eval.evaluate(&mut samples, &mut rng, scratch, &mut nonfinite);
                ((c.length, c.y), nonfinite)
            })
            .collect();
        let nonfinite = out.iter().map(|o| o.1).sum();
        (out.into_iter().map(|o| o.0).collect(), nonfinite)
    }

    /// The first pass's bootstrap: the length distribution, the normalisation's first estimate, and the chains.
    fn bootstrap(&mut self) {
        let n = bootstrap_states(self.pixels());
        let k_max = self.max_segments.max(1);
        let prior_weights = Lengths::prior_weights(k_max);
        let prior = Lengths::from_weights(&prior_weights);
        let (first, nf1) = self.bootstrap_stage(&prior, 0, n);
        // Each length's share of the luminance (the states' values are already divided by the prior's
        // probabilities), mixed with the prior.
        let mut per_length = vec![0.0f64; k_max as usize];
        for &(k, y) in &first {
            per_length[k as usize - 1] += y as f64;
        }
        let total: f64 = per_length.iter().sum();
        let prior_total: f64 = prior_weights.iter().sum();
        let lengths = if total > 0.0 {
            let mixed: Vec<f64> = per_length
                .iter()
                .zip(&prior_weights)
                .map(|(&w, &q)| (1.0 - LENGTH_FLOOR) * w / total + LENGTH_FLOOR * q / prior_total)
                .collect();
            Lengths::from_weights(&mixed)
        } else {
            prior
        };
        let (second, nf2) = self.bootstrap_stage(&lengths, 1, n);
        self.counts.nonfinite += nf1 + nf2;
        let ys: Vec<f64> = second.iter().map(|&(_, y)| y as f64).collect();
        self.counts.y_sum = first.iter().map(|&(_, y)| y as f64).sum::<f64>() + ys.iter().sum::<f64>();
        self.counts.y_count = 2 * n;
        let total: f64 = ys.iter().sum();
        let chains = if total > 0.0 {
            // Systematic resampling: chain c starts from the state where (c + u) / C of the luminance is reached.
            let count = chain_count(self.pixels());
            let u = PathRng::new(self.seed, BOOTSTRAP_PASS, u64::MAX).next_f64();
            let eval = self.evaluator(&lengths);
            let mut cdf = Vec::with_capacity(ys.len());
            let mut acc = 0.0;
            for y in &ys {
                acc += y;
                cdf.push(acc);
            }
            let picks: Vec<u64> = (0..count)
                .map(|c| {
                    let target = (c as f64 + u) / count as f64 * total;
                    cdf.partition_point(|&x| x <= target).min(ys.len() - 1) as u64
                })
                .collect();
            picks
                .par_iter()
                .map_init(Scratch::default, |scratch, &i| {
                    let mut rng = PathRng::new(self.seed, BOOTSTRAP_PASS, 2 * i + 1);
                    let mut samples = PrimarySamples::fresh();
                    let mut nonfinite = 0;
                    let current = eval.evaluate(&mut samples, &mut rng, scratch, &mut nonfinite);
                    samples.accept();
                    Chain { samples, current }
                })
                .collect()
        } else {
            Vec::new()
        };
        self.boot = Some(Bootstrap { chains, lengths });
    }

    /// Steps of each chain in a pass: together about one per pixel.
    fn steps_per_chain(&self, chains: usize) -> u64 {
        self.pixels().div_ceil(chains.max(1) as u64)
    }
}

/// `steps` steps of one chain, drawing its mutations from `rng`.
fn run_chain(eval: &Evaluator, chain: &mut Chain, rng: &mut PathRng, steps: u64, scratch: &mut Scratch) -> ChainPass {
    let mut deposits = Vec::with_capacity(2 * steps as usize);
    let (mut y_large, mut large, mut accepted, mut nonfinite) = (0.0f64, 0u64, 0u64, 0u64);
    for _ in 0..steps {
        chain.samples.start_step(rng);
        let is_large = chain.samples.large;
        let proposal = eval.evaluate(&mut chain.samples, rng, scratch, &mut nonfinite);
        if is_large {
            y_large += proposal.y as f64;
            large += 1;
        }
        // A chain starts from a state of positive luminance and never accepts one of zero.
        let cur = chain.current;
        let a = (proposal.y / cur.y).min(1.0);
        if a > 0.0 {
            deposits.push((proposal.pixel, proposal.rgb() * (a / proposal.y)));
        }
        if a < 1.0 {
            deposits.push((cur.pixel, cur.rgb() * ((1.0 - a) / cur.y)));
        }
        if rng.next_1d() < a {
            chain.samples.accept();
            chain.current = proposal;
            accepted += 1;
        } else {
            chain.samples.reject();
        }
    }
    (deposits, y_large, large, accepted, nonfinite)
}

/// The state a checkpoint keeps.
#[derive(Serialize, Deserialize)]
struct MltState<'a> {
    sum: Cow<'a, [[ExactSum; 3]]>,
    boot: Option<Cow<'a, Bootstrap>>,
    counts: Counts,
}

impl crate::Progressive for MltRender<'_> {
    /// The first pass runs the bootstrap; every pass then moves chain `c` by its steps with mutations from the
    /// stream `(seed, pass, c)`.
    fn run_pass(&mut self, pass: u64) -> crate::PassWork {
        let mut work = 0;
        if self.boot.is_none() {
            self.bootstrap();
            work += 2 * bootstrap_states(self.pixels());
        }
        let mut boot = self.boot.take().expect("bootstrapped");
        let steps = self.steps_per_chain(boot.chains.len());
        let results: Vec<ChainPass> = {
            let eval = self.evaluator(&boot.lengths);
            let seed = self.seed;
            boot.chains
                .par_iter_mut()
                .enumerate()
                .map_init(Scratch::default, |scratch, (c, chain)| {
                    let mut rng = PathRng::new(seed, pass, c as u64);
                    run_chain(&eval, chain, &mut rng, steps, scratch)
                })
                .collect()
        };
        for (deposits, y_large, large, accepted, nonfinite) in &results {
            for &(p, v) in deposits {
                let s = &mut self.film.sum[p as usize];
                s[0].add(v.r as f64);
                s[1].add(v.g as f64);
                s[2].add(v.b as f64);
            }
            self.counts.y_sum += y_large;
            self.counts.y_count += large;
            self.counts.accepted += accepted;
            self.counts.nonfinite += nonfinite;
        }
        let pass_steps = steps * boot.chains.len() as u64;
        self.counts.steps += pass_steps;
        self.boot = Some(boot);
        self.counts.passes += 1;
        crate::PassWork { paths: work + pass_steps, photons: 0 }
    }

    /// The deposits times b / M.
    fn image(&self) -> crate::Image {
        let b = if self.counts.y_count > 0 { self.counts.y_sum / self.counts.y_count as f64 } else { 0.0 };
        if b <= 0.0 || self.counts.steps == 0 {
            return crate::Image::new(self.film.width, self.film.height);
        }
        self.film.to_image(self.counts.steps as f64 / b)
    }

    fn finish_stats(&self, stats: &mut crate::RenderStats) {
        stats.nonfinite_samples = self.counts.nonfinite;
        stats.extra.insert("mutations".into(), self.counts.steps.into());
        let rate = if self.counts.steps > 0 { self.counts.accepted as f64 / self.counts.steps as f64 } else { 0.0 };
        stats.extra.insert("acceptance_rate".into(), rate.into());
        if let Some(boot) = &self.boot {
            stats.extra.insert("chains".into(), (boot.chains.len() as u64).into());
        }
        stats.extra.insert("bootstrap_states".into(), (2 * bootstrap_states(self.pixels())).into());
        if self.counts.y_count > 0 {
            stats.extra.insert("normalisation".into(), (self.counts.y_sum / self.counts.y_count as f64).into());
        }
    }

    fn rate_unit(&self) -> &'static str {
        "mutations/s"
    }

    fn save_state(&self, out: &mut dyn std::io::Write) -> Result<(), postcard::Error> {
        let state = MltState {
            sum: Cow::Borrowed(&self.film.sum),
            boot: self.boot.as_ref().map(Cow::Borrowed),
            counts: self.counts,
        };
        crate::checkpoint::encode(out, &state)
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), String> {
        let s: MltState = crate::checkpoint::decode(state)?;
        if s.sum.len() != self.film.sum.len() {
            return Err("the checkpoint's film does not match this render's".into());
        }
        self.film.sum = s.sum.into_owned();
        self.boot = s.boot.map(Cow::into_owned);
        self.counts = s.counts;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_pick_by_their_cdf() {
        let l = Lengths::from_weights(&[1.0, 3.0]);
        assert_eq!(l.pick(0.0), (1, 0.25));
        assert_eq!(l.pick(0.2499).0, 1);
        assert_eq!(l.pick(0.25), (2, 0.75));
        assert_eq!(l.pick(BELOW_ONE).0, 2);
    }

    /// Small steps are symmetric and keep the uniform distribution: a number moved many times stays uniform
    /// (chi-square over 20 bins), and a rejected step restores every number it moved.
    #[test]
    fn small_steps_keep_numbers_uniform_and_reject_restores() {
        let mut rng = PathRng::new(7, 0, 0);
        let mut s = PrimarySamples::fresh();
        let first: Vec<f32> = (0..4).map(|i| s.get(i, &mut rng)).collect();
        s.accept();
        s.start_step(&mut rng);
        for i in 0..4 {
            s.get(i, &mut rng);
        }
        s.reject();
        assert_eq!(s.x.iter().map(|c| c.value).collect::<Vec<_>>(), first);
        let bins = 20;
        let n = 20_000;
        let mut counts = vec![0.0f64; bins];
        for i in 0..n {
            let mut rng = PathRng::new(11, 1, i);
            let mut s = PrimarySamples::fresh();
            s.get(0, &mut rng);
            s.accept();
            for _ in 0..50 {
                s.start_step(&mut rng);
                s.large = false;
                s.get(0, &mut rng);
                s.accept();
            }
            let v = s.x[0].value;
            assert!((0.0..1.0).contains(&v));
            counts[(v * bins as f32) as usize] += 1.0;
        }
        let expected = vec![n as f64 / bins as f64; bins];
        caustic_sampling::testing::assert_chi_square(&counts, &expected, "small steps");
    }
}
