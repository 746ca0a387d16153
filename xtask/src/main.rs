//! Project automation: `cargo xtask <task>`.
//!
//! | task | what it does |
//! |---|---|
//! | `ci` | formatting check, clippy with warnings as errors, and the whole test suite, as `.ci/run` does |

mod bench;

use anyhow::{bail, Context, Result};
use std::process::Command;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("ci") => ci(),
        Some("bench") => bench::bench(&args[1..]),
        Some(other) => bail!("unknown task `{other}`; tasks: ci"),
        None => {
            eprintln!("usage: cargo xtask <task>\n\ntasks:\n  ci    formatting, lints and tests, as CI runs them\n  bench [--quick]  every benchmark, short, into docs/performance.md");
            Ok(())
        }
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
    run(Command::new(&cargo).args(["clippy", "--workspace", "--all-targets", "--release", "--", "-D", "warnings"]))?;
    run(Command::new(&cargo).args(["test", "--workspace", "--release"]))
}
