//! One module per subcommand: each has `Args` (clap) and
//! `run(args) -> anyhow::Result<i32>` returning the exit status.

pub(crate) mod audit;
pub(crate) mod config;
pub(crate) mod diff;
pub(crate) mod evaluate;
pub(crate) mod experiment;
pub(crate) mod export;
pub(crate) mod ingest;
pub(crate) mod replay;
pub(crate) mod report;
pub(crate) mod simulate;
pub(crate) mod trend;
