//! The replay's output rows (one struct per run-folder table, see
//! docs/run-format.md) and the `ReplaySink` trait they are written through,
//! with an in-memory sink for tests and the library. Must not encode files
//! (that is `parquet_sink`) nor hold tracker logic.

use crate::model::SensorIdx;

/// Why a plot has the track it has, or none (`associations.parquet`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Outcome {
    /// Updated an existing track that is (or became) confirmed.
    Associated,
    /// Started a track that became confirmed.
    Initiated,
    /// Inside the gate of a confirmed track but lost the assignment to a
    /// better plot of the same batch; starts nothing (a split plot or a
    /// second reply, not a new target).
    GatedOut,
    /// Went to a tentative track that was deleted without being confirmed
    /// (or started one): noise, no track.
    Clutter,
    /// Every track whose gate it fell in carried a conflicting Mode S or
    /// Mode 3/A code; it started a track of its own (the row's track id
    /// when that track was confirmed, else null).
    Conflict,
}

impl Outcome {
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Associated => "associated",
            Outcome::Initiated => "initiated",
            Outcome::GatedOut => "gated_out",
            Outcome::Clutter => "clutter",
            Outcome::Conflict => "conflict",
        }
    }
}

/// One track update (`tracks.parquet`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackRow {
    pub track_id: u64,
    /// ns since the Unix epoch, UTC (after clock correction).
    pub time_ns: i64,
    pub x_m: f64,
    pub y_m: f64,
    pub vx_mps: f64,
    pub vy_mps: f64,
    /// The track's height (m), climb rate (m/s) and the height's standard
    /// error (m) from its altitude filter; `None` while the track has had
    /// no measured height (the filter then holds only the configured
    /// default cruise height, which is not written).
    pub alt_m: Option<f64>,
    pub alt_rate_mps: Option<f64>,
    pub alt_sigma_m: Option<f64>,
    /// The height's source: `mode_c`, `radar_3d` or `none`.
    pub alt_source: &'static str,
    pub p_xx: f64,
    pub p_xy: f64,
    pub p_yy: f64,
    pub p_vxvx: f64,
    pub p_vyvy: f64,
    pub mode_cv: f64,
    pub mode_turn: f64,
    pub sensor: SensorIdx,
    pub plot_id: u64,
    pub confirmed: bool,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// The 12-bit Mode 3/A code (written as four octal digits).
    pub mode3a: Option<u16>,
    /// The 24-bit Mode S address (written as six hex digits).
    pub mode_s: Option<u32>,
    /// Aircraft the track is estimated to hold (group tracking; 1 for a
    /// single aircraft).
    pub group_size: u8,
}

/// One plot's fate (`associations.parquet`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssociationRow {
    pub plot_id: u64,
    pub sensor: SensorIdx,
    pub time_ns: i64,
    pub track_id: Option<u64>,
    pub outcome: Outcome,
    /// Normalised distance squared to the track it went to, or to the
    /// nearest gated track for a gated-out plot.
    pub distance2: Option<f64>,
}

/// One associated plot's deviation (`residuals.parquet`): predicted minus
/// measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualRow {
    pub plot_id: u64,
    pub track_id: u64,
    pub sensor: SensorIdx,
    pub time_ns: i64,
    pub dx_m: f64,
    pub dy_m: f64,
    pub d_range_m: f64,
    pub d_azimuth_deg: f64,
    pub s_xx: f64,
    pub s_xy: f64,
    pub s_yy: f64,
    pub range_m: f64,
    pub azimuth_deg: f64,
    pub maneuvering: bool,
}

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    #[error("writing {file}: {reason}")]
    Write { file: String, reason: String },
}

/// Where the replay puts its rows. Rows arrive in a deterministic order;
/// a sink must keep it.
pub trait ReplaySink {
    fn track(&mut self, row: &TrackRow) -> Result<(), SinkError>;
    fn association(&mut self, row: &AssociationRow) -> Result<(), SinkError>;
    fn residual(&mut self, row: &ResidualRow) -> Result<(), SinkError>;
    /// Whether rows of this time (ns) are written at all: a sink that
    /// keeps only a tail lets the tracker skip building the rows it would
    /// drop. The sink itself still drops them.
    fn keeps(&self, _time_ns: i64) -> bool {
        true
    }
    /// Called once after the last row.
    fn finish(&mut self) -> Result<(), SinkError>;
}

/// Keeps every row in memory (tests, small replays).
#[derive(Debug, Default, Clone)]
pub struct MemorySink {
    pub tracks: Vec<TrackRow>,
    pub associations: Vec<AssociationRow>,
    pub residuals: Vec<ResidualRow>,
    pub finished: bool,
}

impl ReplaySink for MemorySink {
    fn track(&mut self, row: &TrackRow) -> Result<(), SinkError> {
        self.tracks.push(*row);
        Ok(())
    }
    fn association(&mut self, row: &AssociationRow) -> Result<(), SinkError> {
        self.associations.push(*row);
        Ok(())
    }
    fn residual(&mut self, row: &ResidualRow) -> Result<(), SinkError> {
        self.residuals.push(*row);
        Ok(())
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        self.finished = true;
        Ok(())
    }
}

/// Drops every row (benchmarks of the tracker alone).
#[derive(Debug, Default, Clone, Copy)]
pub struct NullSink;

impl ReplaySink for NullSink {
    fn track(&mut self, _row: &TrackRow) -> Result<(), SinkError> {
        Ok(())
    }
    fn association(&mut self, _row: &AssociationRow) -> Result<(), SinkError> {
        Ok(())
    }
    fn residual(&mut self, _row: &ResidualRow) -> Result<(), SinkError> {
        Ok(())
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        Ok(())
    }
}
