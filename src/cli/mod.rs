//! One module per subcommand: each has `Args` (clap) and
//! `run(args) -> anyhow::Result<i32>` returning the exit status.

pub mod audit;
pub mod config;
pub mod diff;
pub mod evaluate;
pub mod experiment;
pub mod export;
pub mod ingest;
pub mod replay;
pub mod report;
pub mod simulate;
pub mod trend;
