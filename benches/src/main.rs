//! Runs the short form of every benchmark in one process and prints the
//! figures as JSON on standard output, progress on standard error.
//!
//! `caustic-bench-report [--quick]`; `cargo xtask bench` runs it.

fn main() {
    let quick = std::env::args().skip(1).any(|a| a == "--quick");
    let report = caustic_benches::report(quick, |what| eprintln!("bench: {what}"));
    println!("{}", serde_json::to_string_pretty(&report).expect("figures serialise"));
}
