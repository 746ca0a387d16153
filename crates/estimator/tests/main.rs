//! The integration tests of this package, as modules of one executable:
//! each file directly under `tests/` would otherwise be linked on its own.

mod common;
mod gather;
mod grid;
mod long_runs;
mod progressive;
