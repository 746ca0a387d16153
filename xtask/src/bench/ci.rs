//! `cargo xtask bench --ci`: instruction counts that can gate a merge.
//!
//! Wall-clock times on a shared CI machine move with its load, but callgrind counts the same instructions for
//! the same binary and inputs whatever the load. This task builds the `ci_counts` example of the benches
//! package with the release profile, which is what ships, and counts every workload it lists in a process of
//! its own under `valgrind --tool=callgrind`, at two sizes; the difference of the two counts divided by the
//! difference of the units of work (rays, photons, triangles built, passes) is the figure of one unit, free
//! of loading and set-up.
//!
//! It writes the figures in the Bencher Metric Format (BMF), one benchmark per workload with the measure
//! `instructions`, to `target/bench-ci/bench.json` (or `--output PATH`), and a Markdown table to standard
//! output and beside the JSON (`bench.md`).
//!
//! `--compare REV` extracts commit REV with `git archive` under `target/bench-ci/baseline-<commit>/`, adds
//! this tree's `ci_counts` if it lacks one, builds and measures it, and compares; `--baseline FILE` compares
//! with a BMF file of an earlier run instead. A metric that grows by more than `--threshold PCT` (2 by
//! default) fails the task; decreases, small changes and metrics present on one side only do not.
//!
//! `--self-test` checks the gate itself: it counts one workload twice as it is and once with 10% more queries
//! (`CAUSTIC_BENCH_CI_EXTRA_WORK`), and fails unless the gate passes the first pair and fails the second.

use super::{callgrind, extract_tree, have_valgrind};
use crate::common::{take_flag, take_value};
use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The example of the benches package that runs one workload.
const PROGRAM: &str = "ci_counts";
/// The measure that the gate applies to, lower being better. Other measures of a baseline file are shown but
/// not gated, since this task does not know which way is better for them.
const MEASURE: &str = "instructions";
/// The allowed growth of a metric in percent.
const DEFAULT_THRESHOLD: f64 = 2.0;
/// The variable through which `ci_counts` repeats a share of its queries, for the self-test only.
const EXTRA_WORK: &str = "CAUSTIC_BENCH_CI_EXTRA_WORK";
/// The workload of the self-test, and the extra work in percent that must fail the gate.
const SELF_TEST_WORKLOAD: &str = "bvh/closest-hit/obvhs/cornell-area";
const SELF_TEST_EXTRA_PERCENT: f64 = 10.0;

/// One measure of a benchmark in BMF: `{"value": N}`, with the optional bounds other tools write.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metric {
    pub value: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_value: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper_value: Option<f64>,
}

/// A BMF document: benchmark name to measure name to metric. Sorted maps, so that the same figures always give
/// the same file.
pub type Bmf = BTreeMap<String, BTreeMap<String, Metric>>;

/// The text of a BMF document, ending with a newline.
pub fn write_bmf(bmf: &Bmf) -> String {
    serde_json::to_string_pretty(bmf).expect("BMF serialises") + "\n"
}

/// Parses a BMF document.
pub fn read_bmf(text: &str) -> Result<Bmf> {
    serde_json::from_str(text).context("not a Bencher Metric Format (BMF) document")
}

/// The options of `bench --ci`.
#[derive(Debug, Default, PartialEq)]
struct Options {
    output: Option<PathBuf>,
    compare: Option<String>,
    baseline: Option<PathBuf>,
    threshold: f64,
    self_test: bool,
}

fn parse_args(mut args: Vec<String>) -> Result<Options> {
    let output = take_value(&mut args, "--output")?.map(PathBuf::from);
    let compare = take_value(&mut args, "--compare")?;
    let baseline = take_value(&mut args, "--baseline")?.map(PathBuf::from);
    let threshold = match take_value(&mut args, "--threshold")? {
        Some(t) => {
            let v: f64 = t.parse().with_context(|| format!("--threshold takes a percentage, not `{t}`"))?;
            ensure!(v.is_finite() && v >= 0.0, "--threshold must be a percentage of at least 0, not `{t}`");
            v
        }
        None => DEFAULT_THRESHOLD,
    };
    let self_test = take_flag(&mut args, "--self-test");
    if let Some(a) = args.first() {
        bail!(
            "unknown argument `{a}` to bench --ci (expected --output PATH, --compare REV, --baseline FILE, \
             --threshold PCT or --self-test)"
        );
    }
    ensure!(compare.is_none() || baseline.is_none(), "--compare and --baseline exclude each other");
    ensure!(
        !self_test || (compare.is_none() && baseline.is_none() && output.is_none()),
        "--self-test takes no --compare, --baseline or --output"
    );
    Ok(Options { output, compare, baseline, threshold, self_test })
}

pub fn run(args: Vec<String>) -> Result<()> {
    let options = parse_args(args)?;
    let start = Instant::now();
    if !have_valgrind() {
        bail!(
            "valgrind is not installed: `bench --ci` counts instructions with callgrind \
             (on Debian or Ubuntu: `apt-get install valgrind`)"
        );
    }
    let root = crate::common::root();
    let dir = root.join("target/bench-ci");
    std::fs::create_dir_all(&dir)?;
    let embree = std::env::var_os("EMBREE_DIR").is_some();
    if !embree {
        eprintln!("bench --ci: EMBREE_DIR is not set, so Embree is left out");
    }
    let program = build(&root, None, embree)?;
    if options.self_test {
        self_test(&program, options.threshold, &dir)?;
        eprintln!("bench --ci --self-test: passed in {:.0} s", start.elapsed().as_secs_f64());
        return Ok(());
    }
    let measured = measure(&program, None, None)?;
    let current = to_bmf(&measured);
    let json = options.output.unwrap_or_else(|| dir.join("bench.json"));
    if let Some(parent) = json.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(&json, write_bmf(&current))?;
    let mut md = figures_table(&measured);
    let baseline = match (&options.compare, &options.baseline) {
        (Some(rev), _) => Some((format!("commit {rev}"), baseline_of_commit(&root, &dir, rev, embree)?)),
        (_, Some(file)) => {
            let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
            Some((file.display().to_string(), read_bmf(&text).with_context(|| file.display().to_string())?))
        }
        _ => None,
    };
    let comparison = baseline.map(|(name, b)| {
        let c = compare(&b, &current, options.threshold);
        md.push('\n');
        md.push_str(&c.table(&name));
        c
    });
    println!("{md}");
    let md_path = json.with_extension("md");
    std::fs::write(&md_path, &md)?;
    eprintln!(
        "bench --ci: wrote {} and {} in {:.0} s",
        json.display(),
        md_path.display(),
        start.elapsed().as_secs_f64()
    );
    if let Some(c) = comparison {
        c.verdict()?;
    }
    Ok(())
}

/// Builds `ci_counts` of the tree at `dir` with the release profile, into `target` or the tree's own target
/// directory, and returns the program's path.
fn build(dir: &Path, target: Option<&Path>, embree: bool) -> Result<PathBuf> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(dir).args(["build", "--release", "-q", "-p", "caustic-benches", "--example", PROGRAM]);
    if embree {
        cmd.args(["--features", "embree"]);
    }
    if let Some(t) = target {
        cmd.env("CARGO_TARGET_DIR", t);
    }
    crate::run(&mut cmd)?;
    let target = match target {
        Some(t) => t.to_path_buf(),
        None => std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| dir.join("target"), PathBuf::from),
    };
    Ok(target.join("release/examples").join(PROGRAM))
}

/// The counts of one workload at its two sizes.
#[derive(Clone, Debug, PartialEq)]
struct Measured {
    name: String,
    unit: String,
    units: [u64; 2],
    instructions: [u64; 2],
}

impl Measured {
    /// Instructions of one unit of work: the difference of the counts over the difference of the units, to
    /// two decimals so that the file does not carry digits that mean nothing.
    fn per_unit(&self) -> f64 {
        let d = self.instructions[1] as f64 - self.instructions[0] as f64;
        let u = self.units[1].saturating_sub(self.units[0]).max(1) as f64;
        (d / u * 100.0).round() / 100.0
    }
}

/// Counts every workload of `program` (or only `only`) under callgrind, with `extra` percent of extra work.
fn measure(program: &Path, extra: Option<f64>, only: Option<&str>) -> Result<Vec<Measured>> {
    let out =
        Command::new(program).arg("--list").output().with_context(|| format!("cannot run {}", program.display()))?;
    ensure!(out.status.success(), "{} --list failed: {}", program.display(), String::from_utf8_lossy(&out.stderr));
    let list = String::from_utf8_lossy(&out.stdout).into_owned();
    let mut rows = Vec::new();
    for line in list.lines() {
        let (name, unit) = line.split_once(' ').with_context(|| format!("a workload without a unit: `{line}`"))?;
        if only.is_some_and(|o| o != name) {
            continue;
        }
        let mut units = [0; 2];
        let mut instructions = [0; 2];
        for (i, size) in ["1", "2"].into_iter().enumerate() {
            let mut cmd = Command::new(program);
            cmd.args([name, size]);
            match extra {
                Some(p) => cmd.env(EXTRA_WORK, p.to_string()),
                None => cmd.env_remove(EXTRA_WORK),
            };
            let (count, stdout) = callgrind(&cmd)?;
            units[i] = parse_units(&stdout).with_context(|| format!("no units in the output of {name}: {stdout}"))?;
            instructions[i] = count;
        }
        let m = Measured { name: name.into(), unit: unit.into(), units, instructions };
        eprintln!("bench --ci: {name}: {} instructions per {unit}", m.per_unit());
        rows.push(m);
    }
    ensure!(
        !rows.is_empty(),
        "{} lists no workload{}",
        program.display(),
        only.map_or(String::new(), |o| format!(" `{o}`"))
    );
    Ok(rows)
}

/// The count of `units: N`, the last line `ci_counts` prints.
fn parse_units(stdout: &str) -> Option<u64> {
    stdout.lines().find_map(|l| l.strip_prefix("units: ")).and_then(|n| n.trim().parse().ok())
}

fn to_bmf(measured: &[Measured]) -> Bmf {
    measured
        .iter()
        .map(|m| {
            let metric = Metric { value: m.per_unit(), lower_value: None, upper_value: None };
            (m.name.clone(), BTreeMap::from([(MEASURE.to_string(), metric)]))
        })
        .collect()
}

/// The Markdown table of one run, ending with a newline.
fn figures_table(measured: &[Measured]) -> String {
    let mut s = format!(
        "Instructions counted by callgrind at commit {}: per unit, the difference of the counts at sizes 1 and 2 \
         over the difference of their units.\n\n",
        crate::common::commit()
    );
    s.push_str("| benchmark | instructions per unit | unit | units at sizes 1, 2 | instructions at size 1 | instructions at size 2 |\n");
    s.push_str("|---|---:|---|---:|---:|---:|\n");
    for m in measured {
        let _ = writeln!(
            s,
            "| {} | {:.1} | {} | {}, {} | {} | {} |",
            m.name,
            m.per_unit(),
            m.unit,
            m.units[0],
            m.units[1],
            m.instructions[0],
            m.instructions[1]
        );
    }
    s
}

/// The BMF figures of commit `rev`, extracted under `dir` and built into a target directory that every
/// baseline shares, so that the dependencies are compiled once.
fn baseline_of_commit(root: &Path, dir: &Path, rev: &str, embree: bool) -> Result<Bmf> {
    let out = Command::new("git")
        .current_dir(root)
        .args(["rev-parse", "--short=12", "--verify", &format!("{rev}^{{commit}}")])
        .output()
        .context("cannot run git rev-parse")?;
    ensure!(out.status.success(), "`{rev}` is not a commit: {}", String::from_utf8_lossy(&out.stderr).trim());
    let hash = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let tree = dir.join(format!("baseline-{hash}"));
    if !tree.join(".complete").exists() {
        eprintln!("bench --ci: extracting {rev} ({hash}) into {}", tree.display());
        extract_tree(root, &hash, &tree)?;
        std::fs::write(tree.join(".complete"), "")?;
    }
    let example = format!("benches/examples/{PROGRAM}.rs");
    let has_own = Command::new("git")
        .current_dir(root)
        .args(["cat-file", "-e", &format!("{hash}:{example}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_own {
        // Both trees then run the same workloads, each built against its own crates. The copy is renewed on
        // every run, so that an extracted tree kept from an earlier run follows this tree's program.
        eprintln!("bench --ci: {hash} lacks {example}, so this tree's is copied into it");
        std::fs::create_dir_all(tree.join("benches/examples"))?;
        std::fs::copy(root.join(&example), tree.join(&example))?;
    }
    let program = build(&tree, Some(&dir.join("baseline-target")), embree)?;
    let bmf = to_bmf(&measure(&program, None, None)?);
    std::fs::write(dir.join(format!("baseline-{hash}.json")), write_bmf(&bmf))?;
    Ok(bmf)
}

/// One measure of one benchmark on both sides.
#[derive(Clone, Debug, PartialEq)]
pub struct Change {
    pub benchmark: String,
    pub measure: String,
    pub baseline: Option<f64>,
    pub current: Option<f64>,
}

impl Change {
    /// The change in percent of the baseline, when both sides have the metric and the baseline is positive.
    pub fn percent(&self) -> Option<f64> {
        match (self.baseline, self.current) {
            (Some(b), Some(c)) if b > 0.0 => Some((c - b) / b * 100.0),
            _ => None,
        }
    }

    fn gated(&self) -> bool {
        self.measure == MEASURE
    }
}

/// Every metric of two BMF documents side by side, and the threshold of the gate.
#[derive(Clone, Debug)]
pub struct Comparison {
    pub changes: Vec<Change>,
    pub threshold: f64,
}

/// Pairs the metrics of `baseline` and `current`, in sorted order.
pub fn compare(baseline: &Bmf, current: &Bmf, threshold: f64) -> Comparison {
    let mut keys = BTreeSet::new();
    for doc in [baseline, current] {
        for (bench, measures) in doc {
            for measure in measures.keys() {
                keys.insert((bench.clone(), measure.clone()));
            }
        }
    }
    let value = |doc: &Bmf, b: &str, m: &str| doc.get(b).and_then(|ms| ms.get(m)).map(|x| x.value);
    let changes = keys
        .into_iter()
        .map(|(b, m)| Change {
            baseline: value(baseline, &b, &m),
            current: value(current, &b, &m),
            benchmark: b,
            measure: m,
        })
        .collect();
    Comparison { changes, threshold }
}

impl Comparison {
    /// The gated metrics that grew by more than the threshold.
    pub fn regressions(&self) -> Vec<&Change> {
        self.changes.iter().filter(|c| c.gated() && c.percent().is_some_and(|p| p > self.threshold)).collect()
    }

    /// The metrics that one side lacks.
    pub fn missing(&self) -> Vec<&Change> {
        self.changes.iter().filter(|c| c.baseline.is_none() || c.current.is_none()).collect()
    }

    /// Fails, naming the metrics, when any gated metric grew by more than the threshold.
    pub fn verdict(&self) -> Result<()> {
        let r = self.regressions();
        if r.is_empty() {
            return Ok(());
        }
        let names: Vec<String> =
            r.iter().map(|c| format!("{} {} ({:+.2}%)", c.benchmark, c.measure, c.percent().unwrap_or(0.0))).collect();
        bail!("{} metric(s) grew by more than {}%: {}", r.len(), self.threshold, names.join(", "))
    }

    /// The Markdown table of the comparison against `baseline_name`, ending with a newline.
    pub fn table(&self, baseline_name: &str) -> String {
        let mut s = format!(
            "Against {baseline_name}: instructions per unit, and the change in percent of the baseline; \
             an increase of more than {}% fails.\n\n",
            self.threshold
        );
        s.push_str("| benchmark | measure | baseline | current | change | verdict |\n|---|---|---:|---:|---:|---|\n");
        let figure = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
        for c in &self.changes {
            let verdict = match (c.baseline, c.current, c.percent()) {
                (None, _, _) => "missing in the baseline",
                (_, None, _) => "missing in the current run",
                _ if !c.gated() => "not gated",
                (_, _, Some(p)) if p > self.threshold => "REGRESSION",
                (_, _, None) => "not comparable",
                _ => "ok",
            };
            let change = c.percent().map_or("-".to_string(), |p| format!("{p:+.2}%"));
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {change} | {verdict} |",
                c.benchmark,
                c.measure,
                figure(c.baseline),
                figure(c.current)
            );
        }
        let missing = self.missing().len();
        let regressions = self.regressions().len();
        let _ = writeln!(
            s,
            "\n{} metric(s) compared, {regressions} regression(s), {missing} present on one side only.",
            self.changes.len() - missing
        );
        s
    }
}

/// Counts [`SELF_TEST_WORKLOAD`] twice as it is and once with extra work, writes and reads the figures as BMF
/// files, as a CI run would, and fails unless the gate passes the plain runs and fails the other.
fn self_test(program: &Path, threshold: f64, dir: &Path) -> Result<()> {
    let plain = to_bmf(&measure(program, None, Some(SELF_TEST_WORKLOAD))?);
    let again = to_bmf(&measure(program, None, Some(SELF_TEST_WORKLOAD))?);
    let extra = to_bmf(&measure(program, Some(SELF_TEST_EXTRA_PERCENT), Some(SELF_TEST_WORKLOAD))?);
    let through_file = |bmf: &Bmf, name: &str| -> Result<Bmf> {
        let path = dir.join(name);
        std::fs::write(&path, write_bmf(bmf))?;
        read_bmf(&std::fs::read_to_string(&path)?)
    };
    let plain = through_file(&plain, "self-test-plain.json")?;
    let extra = through_file(&extra, "self-test-extra.json")?;
    let itself = compare(&plain, &plain, threshold);
    let rerun = compare(&plain, &again, threshold);
    let worse = compare(&plain, &extra, threshold);
    println!("{}", rerun.table("a first plain run"));
    println!("{}", worse.table(&format!("the plain run, with {SELF_TEST_EXTRA_PERCENT}% extra queries")));
    let mut failures = Vec::new();
    if itself.verdict().is_err() {
        failures.push("the plain figures fail the gate against themselves".to_string());
    }
    match rerun.verdict() {
        Err(e) => failures.push(format!("a second plain run fails the gate: {e}")),
        Ok(()) => {
            let p = rerun.changes.first().and_then(Change::percent).unwrap_or(f64::NAN);
            // Callgrind's counts of this workload differ by a few tens of thousands of instructions from run to
            // run (keys hashed with random seeds while the scene loads), under 0.03% of the 40,000 rays' count; a
            // tenth of a percent would be noise that a gate of a few percent could trip on.
            if p.abs() >= 0.1 {
                failures.push(format!("two plain runs differ by {p:+.4}%, not a repeatable count"));
            }
        }
    }
    match worse.verdict() {
        Ok(()) => failures.push(format!("{SELF_TEST_EXTRA_PERCENT}% extra work passes the gate")),
        Err(e) => {
            eprintln!("bench --ci --self-test: the gate fails as it should: {e}");
            let names: Vec<&str> = worse.regressions().iter().map(|c| c.benchmark.as_str()).collect();
            if names != [SELF_TEST_WORKLOAD] {
                failures.push(format!("the gate names {names:?}, not {SELF_TEST_WORKLOAD}"));
            }
            let p = worse.regressions().first().and_then(|c| c.percent()).unwrap_or(0.0);
            // The repeated queries are the first of the rays, so they cost about the average ray.
            if !(0.5 * SELF_TEST_EXTRA_PERCENT..1.5 * SELF_TEST_EXTRA_PERCENT).contains(&p) {
                failures.push(format!("{SELF_TEST_EXTRA_PERCENT}% extra work changes the count by {p:+.2}%"));
            }
        }
    }
    if !failures.is_empty() {
        bail!("the self-test of the gate failed: {}", failures.join("; "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bmf(figures: &[(&str, f64)]) -> Bmf {
        figures
            .iter()
            .map(|&(name, value)| {
                let metric = Metric { value, lower_value: None, upper_value: None };
                (name.to_string(), BTreeMap::from([(MEASURE.to_string(), metric)]))
            })
            .collect()
    }

    #[test]
    fn a_three_percent_regression_fails_at_two_percent() {
        let base = bmf(&[("bvh/closest-hit/obvhs/bathroom", 1000.0), ("photon-pass/cornell-area", 5000.0)]);
        let current = bmf(&[("bvh/closest-hit/obvhs/bathroom", 1030.0), ("photon-pass/cornell-area", 5000.0)]);
        let c = compare(&base, &current, 2.0);
        let names: Vec<&str> = c.regressions().iter().map(|c| c.benchmark.as_str()).collect();
        assert_eq!(names, ["bvh/closest-hit/obvhs/bathroom"]);
        let e = c.verdict().unwrap_err().to_string();
        assert!(e.contains("bvh/closest-hit/obvhs/bathroom") && e.contains("+3.00%"), "{e}");
        assert!(c.table("base").contains("REGRESSION"));
        // A threshold above the change lets it through.
        assert!(compare(&base, &current, 3.5).verdict().is_ok());
    }

    #[test]
    fn a_one_percent_increase_passes() {
        let c = compare(&bmf(&[("a", 1000.0)]), &bmf(&[("a", 1010.0)]), 2.0);
        assert!(c.verdict().is_ok());
        assert!(c.regressions().is_empty());
    }

    #[test]
    fn the_same_file_passes_against_itself() {
        let b = bmf(&[("a", 1000.0), ("b", 3.5), ("c", 0.0)]);
        let c = compare(&b, &b, 2.0);
        assert!(c.verdict().is_ok());
        assert!(c.missing().is_empty());
        assert_eq!(c.changes.len(), 3);
    }

    #[test]
    fn improvements_pass() {
        let c = compare(&bmf(&[("a", 1000.0)]), &bmf(&[("a", 700.0)]), 2.0);
        assert!(c.verdict().is_ok());
        assert_eq!(c.changes[0].percent(), Some(-30.0));
    }

    #[test]
    fn metrics_on_one_side_only_are_reported_but_not_fatal() {
        let base = bmf(&[("kept", 100.0), ("removed", 100.0)]);
        let current = bmf(&[("kept", 100.0), ("added", 1e9)]);
        let c = compare(&base, &current, 2.0);
        assert!(c.verdict().is_ok());
        let missing: Vec<&str> = c.missing().iter().map(|c| c.benchmark.as_str()).collect();
        assert_eq!(missing, ["added", "removed"]);
        let table = c.table("base");
        assert!(table.contains("| added | instructions | - | 1000000000.0 | - | missing in the baseline |"), "{table}");
        assert!(table.contains("| removed | instructions | 100.0 | - | - | missing in the current run |"), "{table}");
    }

    #[test]
    fn only_instructions_are_gated() {
        let mut base = bmf(&[("a", 100.0)]);
        let mut current = bmf(&[("a", 100.0)]);
        let latency = |value| Metric { value, lower_value: None, upper_value: None };
        base.get_mut("a").unwrap().insert("latency".into(), latency(1.0));
        current.get_mut("a").unwrap().insert("latency".into(), latency(2.0));
        let c = compare(&base, &current, 2.0);
        assert!(c.verdict().is_ok());
        assert!(c.table("base").contains("not gated"));
    }

    #[test]
    fn bmf_is_written_in_sorted_order_and_read_back() {
        let a = bmf(&[("z/last", 2.5), ("a/first", 1.0), ("m/middle", 12345.67)]);
        let b = bmf(&[("m/middle", 12345.67), ("a/first", 1.0), ("z/last", 2.5)]);
        let text = write_bmf(&a);
        assert_eq!(text, write_bmf(&b));
        let (first, middle, last) =
            (text.find("a/first").unwrap(), text.find("m/middle").unwrap(), text.find("z/last").unwrap());
        assert!(first < middle && middle < last, "{text}");
        assert!(text.contains("\"instructions\": {\n      \"value\": 12345.67\n    }"), "{text}");
        assert!(!text.contains("lower_value"));
        assert_eq!(read_bmf(&text).unwrap(), a);
    }

    #[test]
    fn reads_bmf_written_by_other_tools() {
        let text = r#"{
            "benchmark_name": {
                "latency": { "value": 88.0, "lower_value": 87.42, "upper_value": 88.88 },
                "throughput": { "value": 5.55 }
            },
            "my_binary": { "file-size": { "value": 42 } }
        }"#;
        let doc = read_bmf(text).unwrap();
        assert_eq!(doc["benchmark_name"]["latency"].upper_value, Some(88.88));
        assert_eq!(doc["my_binary"]["file-size"].value, 42.0);
        assert!(read_bmf("[1, 2]").is_err());
        assert!(read_bmf(r#"{"a": {"instructions": {"lower_value": 1}}}"#).is_err());
    }

    #[test]
    fn the_figure_of_a_unit_is_the_difference_of_two_sizes() {
        let m = Measured {
            name: "photon-pass/cornell-area".into(),
            unit: "photon".into(),
            units: [10_000, 20_000],
            instructions: [137_370_102, 193_829_082],
        };
        assert_eq!(m.per_unit(), 5645.9);
        assert_eq!(to_bmf(&[m])["photon-pass/cornell-area"][MEASURE].value, 5645.9);
        assert_eq!(parse_units("units: 20000\n"), Some(20_000));
        assert_eq!(parse_units("nothing\n"), None);
    }

    #[test]
    fn arguments_are_checked() {
        let args = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let o = parse_args(args(&["--compare", "origin/main", "--threshold", "1.5"])).unwrap();
        assert_eq!(o.compare.as_deref(), Some("origin/main"));
        assert_eq!(o.threshold, 1.5);
        assert_eq!(parse_args(args(&[])).unwrap().threshold, DEFAULT_THRESHOLD);
        assert!(parse_args(args(&["--quick"])).is_err());
        assert!(parse_args(args(&["stray"])).is_err());
        assert!(parse_args(args(&["--threshold", "-1"])).is_err());
        assert!(parse_args(args(&["--threshold"])).is_err());
        assert!(parse_args(args(&["--compare", "a", "--baseline", "b.json"])).is_err());
        assert!(parse_args(args(&["--self-test", "--baseline", "b.json"])).is_err());
    }
}
