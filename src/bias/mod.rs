//! Bias control (Konle): collection of deviations, spatial bias estimation,
//! time-offset solver on the sensor overlap graph, feedback correction.
//! Must not touch the store or the tracker's internals.
//!
//! `collect` (data collection) -> `spatial` (per-sensor fit) and `graph` +
//! `solver` (clock offsets) -> `control` (the feedback loop, `BiasFeedback`)
//! -> `result` (bias.json and the two Parquet files); `pipelined` runs the
//! control on its own thread beside the replay.

// Numeric kernels index several parallel arrays by one loop variable;
// iterator chains would hide the formulas.
#![allow(clippy::needless_range_loop)]

mod collect;
mod config;
mod control;
pub mod graph;
pub(crate) mod linalg;
mod lowpass;
pub(crate) mod pipelined;
pub mod prior;
pub mod result;
pub mod solver;
mod spatial;

pub use crate::run_folder::{BiasJson, GroupOut, PairOut, SensorEstimate};
pub use collect::CollectRules;
pub use config::{
    BiasConfig, BiasError, CorrectionConfig, FeedbackConfig, GraphConfig, LimitsConfig,
    MemoryConfig,
};
pub use control::BiasControl;
pub use graph::SplitRules;
pub use result::BiasResult;
pub use result::HistoryRow;
pub use spatial::FitRules;
