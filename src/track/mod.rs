//! Centralized multi-sensor tracker and replay: IMM filtering in the system
//! plane with polar measurement models (`filter`), spatial index (`grid`),
//! GNN assignment (`assign`), track lifecycle (`tracker`), the time-ordered
//! replay driver with bias-control hooks (`replay`), output rows and sinks
//! (`sink`, `parquet_sink`) and `run.json` (`run`). Reads plots from any
//! iterator; must not reach into the store's files or the bias control's
//! internals (only `model::BiasFeedback`).

mod assign;
mod config;
pub(crate) mod filter;
mod grid;
mod parquet_sink;
mod readahead;
pub mod replay;
mod run;
mod sink;
mod table;
pub mod tracker;

pub use config::{
    AltitudeConfig, ConfigError, FilterConfig, GateConfig, LifecycleConfig, StreamConfig,
    TrackerConfig,
};
pub use parquet_sink::ParquetSink;
pub use replay::{replay, replay_exhaustive, ReplaySummary};
pub use run::{write_run_json, RunInfo};
pub use sink::{
    AssociationRow, MemorySink, NullSink, Outcome, ReplaySink, ResidualRow, SinkError, TrackRow,
};
pub use tracker::{Counts, OUTCOMES};

use crate::model::SensorIdx;

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    #[error("tracker configuration: {0}")]
    Config(#[from] ConfigError),
    #[error("sensor {id}: {reason}")]
    Sensor { id: String, reason: String },
    #[error("reading plots: {0}")]
    Input(Box<dyn std::error::Error + Send + Sync>),
    #[error(
        "plot {plot_id:016x} names sensor index {sensor} but only {sensors} sensors are described"
    )]
    UnknownSensor {
        plot_id: u64,
        sensor: SensorIdx,
        sensors: usize,
    },
    #[error("plot {plot_id:016x}: {reason}")]
    Correction { plot_id: u64, reason: String },
    #[error(transparent)]
    Sink(#[from] SinkError),
}
