//! Project automation: `cargo xtask <task>`.
//!
//! | task | what it does |
//! |---|---|
//! | `ci` | formatting check, clippy with warnings as errors, and the whole test suite, as `.ci/run` does |
//! | `refs [SCENE...]` | renders the reference image of each reference scene (long runs) |
//! | `regress [--quick] [SCENE...]` | renders each scene with a small fixed budget and compares it with its reference |
//! | `converge SCENE... \| --all` | error against time and photons for every method, plots and tables |
//! | `converge --radius-sweep SCENE... \| --all` | ppm's error at equal time over initial radii, against the density rule |
//! | `errors SCENE... \| --all` | the estimated error against the measured one, per pass, and renders stopped at a target error, into `docs/error-estimation.md` |
//! | `relmse IMAGE.exr REFERENCE.exr` | the relMSE of an image against a reference, as the suite measures it and untrimmed |
//! | `export [SCENE...]` | writes each reference scene as binary glTF beside it |
//! | `bench [--quick] [--effects]` | every benchmark, short, in one process, into `docs/performance.md` |
//! | `bench --ci [--compare REV \| --baseline FILE] [--threshold PCT] [--output PATH]` | instructions per ray, photon, triangle built and pass, counted by callgrind, into `target/bench-ci/bench.json` (BMF) and `bench.md`; fails when a metric grows by more than PCT percent (2) over the baseline |
//! | `bench --ci --self-test` | checks that the gate passes a repeated count and fails 10% of extra work |

mod bench;
mod common;
mod converge;
mod errors;
mod export;
mod radius_sweep;
mod refs;
mod regress;

use anyhow::{bail, Context, Result};
use std::process::Command;

const USAGE: &str = "usage: cargo xtask <task>

tasks:
  ci                              formatting, lints and tests, as CI runs them
  refs [SCENE...] [--seconds S]   render the reference images (long runs)
  regress [--quick] [SCENE...]    compare small renders with the references
          [--calibrate] [--seeds N] [--markdown FILE]
  converge SCENE... | --all       error against time for each method
          [--methods ppm,sppm,pppm,pm,pt,bdpt,vcm,mlt] [--seconds T] [--photons N]
          [--out DIR] [--report FILE]
  converge --radius-sweep SCENE... | --all
                                  ppm at equal time over initial radii
          [--seconds T] [--seeds N] [--density-scales K,...] [--report FILE]
  errors SCENE... | --all         estimated against measured error, per pass;
          [--methods ppm,sppm,pppm,pt] [--seconds T] [--targets 0.01,0.003]
          [--confidence P] [--report FILE]
  relmse IMAGE.exr REFERENCE.exr  an image's relMSE against a reference (suite's
                                  definition, and with no pixel left out)
  export [SCENE...]               write the reference scenes as glTF (scene.glb)
  bench [--quick] [--effects]     every benchmark, short, into docs/performance.md
  bench --ci [--compare REV | --baseline FILE] [--threshold PCT] [--output PATH]
                                  instruction counts under callgrind, into
                                  target/bench-ci/bench.json (BMF); fails when a
                                  metric grows by more than PCT percent (2)
  bench --ci --self-test          check that the gate fails on 10% extra work";

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("ci") => ci(),
        Some("refs") => refs::run(&args[1..]),
        Some("regress") => regress::run(&args[1..]),
        Some("converge") if args[1..].iter().any(|a| a == "--radius-sweep") => radius_sweep::run(&args[1..]),
        Some("converge") => converge::run(&args[1..]),
        Some("errors") => errors::run(&args[1..]),
        Some("export") => export::run(&args[1..]),
        Some("relmse") => relmse(&args[1..]),
        Some("bench") => bench::bench(&args[1..]),
        Some("-h" | "--help") | None => {
            eprintln!("{USAGE}");
            Ok(())
        }
        Some(other) => Err(anyhow::anyhow!("unknown task `{other}`\n\n{USAGE}")),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cmd: &mut Command) -> Result<()> {
    eprintln!("$ {cmd:?}");
    let status = cmd.status().with_context(|| format!("cannot run {cmd:?}"))?;
    if !status.success() {
        bail!("{cmd:?} failed with {status}");
    }
    Ok(())
}

/// The checks CI runs, in the order that fails fastest.
fn ci() -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    run(Command::new(&cargo).args(["fmt", "--all", "--", "--check"]))?;
    run(Command::new(&cargo).args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--profile",
        "tests",
        "--",
        "-D",
        "warnings",
    ]))?;
    run(Command::new(&cargo).args(["test", "--workspace", "--profile", "tests"]))
}

/// `cargo xtask relmse IMAGE REFERENCE`: the relMSE of an EXR image against a reference EXR, with the suite's
/// 0.1% of outlying pixels left out, with none left out, and with only the pixels that see a light left out.
fn relmse(args: &[String]) -> Result<()> {
    let [image, reference] = args else {
        bail!("usage: cargo xtask relmse IMAGE.exr REFERENCE.exr");
    };
    let read =
        |p: &String| caustic_render::output::read_exr(std::path::Path::new(p)).map_err(|e| anyhow::anyhow!("{p}: {e}"));
    let (image, reference) = (read(image)?, read(reference)?);
    let trimmed = common::relmse(&image, &reference)?;
    let all = common::relmse_trimmed(&image, &reference, 0.0)?;
    let unlit = common::relmse_unlit(&image, &reference)?;
    println!(
        "relMSE {trimmed:.4e} (0.1% of pixels left out), {all:.4e} (none left out), {unlit:.4e} (pixels that see a \
         light left out)"
    );
    Ok(())
}
