//! `manifest.json`: every ingested file with its hash, counts and warnings,
//! every part of the store, and the sensor table in force. It is the
//! store's commit point (written last, atomically) and the reader trusts
//! nothing that it does not list.

use super::{layout, StoreError};
use crate::model::Sensor;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub(crate) const FORMAT: &str = "radalign.store/1";

/// How the input was accounted for. Two balances always hold:
/// `messages = sensor_messages + plot_messages + quarantined_messages + skipped`
/// and `plots = stored + duplicates + quarantined_plots`.
/// A message that decoded into plots is a plot message whatever then
/// happens to its plots; a message quarantined as a whole (bad JSON, bad
/// sensor id, ...) yields no plots. `quarantined` is
/// `quarantined_messages + quarantined_plots`, so for single-plot messages
/// `messages = stored + duplicates + quarantined + skipped + sensor_messages`.
/// Messages inside a corrupt chunk cannot be counted; such chunks are
/// counted in `quarantined_chunks`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputCounts {
    pub messages: u64,
    pub sensor_messages: u64,
    pub plot_messages: u64,
    pub quarantined_messages: u64,
    /// Messages of other schema names.
    pub skipped: u64,
    /// Plots decoded from plot messages.
    pub plots: u64,
    pub stored: u64,
    pub duplicates: u64,
    pub quarantined_plots: u64,
    pub quarantined: u64,
    pub quarantined_chunks: u64,
}

impl InputCounts {
    pub fn add(&mut self, o: &InputCounts) {
        self.messages += o.messages;
        self.sensor_messages += o.sensor_messages;
        self.plot_messages += o.plot_messages;
        self.quarantined_messages += o.quarantined_messages;
        self.skipped += o.skipped;
        self.plots += o.plots;
        self.stored += o.stored;
        self.duplicates += o.duplicates;
        self.quarantined_plots += o.quarantined_plots;
        self.quarantined += o.quarantined;
        self.quarantined_chunks += o.quarantined_chunks;
    }

    /// Whether both balances hold (and `quarantined` is their sum).
    pub fn balanced(&self) -> bool {
        self.messages
            == self.sensor_messages + self.plot_messages + self.quarantined_messages + self.skipped
            && self.plots == self.stored + self.duplicates + self.quarantined_plots
            && self.quarantined == self.quarantined_messages + self.quarantined_plots
    }
}

/// One ingested recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileEntry {
    /// The path as given on the command line (lossy UTF-8).
    pub file: String,
    pub sha256: String,
    pub bytes: u64,
    pub counts: InputCounts,
    pub warnings: Vec<String>,
}

/// One plot part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartEntry {
    /// Relative to the store, `/`-separated.
    pub path: String,
    pub date: String,
    pub sensor: String,
    pub rows: u64,
    pub min_time_ns: i64,
    pub max_time_ns: i64,
    /// SHA-256 of the part file as committed; the reader refuses a part
    /// that no longer matches (absent in stores written before it was
    /// recorded, whose parts are then checked by row count only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
}

/// One quarantine part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuarantineEntry {
    pub path: String,
    pub rows: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    /// The sensor descriptions in force, sorted by id (a copy of sensors.json).
    pub sensors: Vec<Sensor>,
    pub files: Vec<FileEntry>,
    /// Sorted by path.
    pub parts: Vec<PartEntry>,
    pub quarantine: Vec<QuarantineEntry>,
    pub totals: InputCounts,
}

impl Default for Manifest {
    fn default() -> Self {
        Manifest {
            format: FORMAT.to_string(),
            sensors: Vec::new(),
            files: Vec::new(),
            parts: Vec::new(),
            quarantine: Vec::new(),
            totals: InputCounts::default(),
        }
    }
}

impl Manifest {
    /// Reads `DIR/manifest.json`; `Ok(None)` if the store has none yet.
    pub fn load(store: &Path) -> Result<Option<(Manifest, Vec<u8>)>, StoreError> {
        let path = store.join(layout::MANIFEST);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(StoreError::io(path, e)),
        };
        let m: Manifest = serde_json::from_slice(&bytes).map_err(|source| StoreError::Json {
            path: path.clone(),
            source,
        })?;
        m.check(&path)?;
        Ok(Some((m, bytes)))
    }

    /// Rejects a manifest that could lead the reader outside the store.
    fn check(&self, path: &Path) -> Result<(), StoreError> {
        if self.format != FORMAT {
            return Err(StoreError::format(
                path,
                format!("format is {:?}, expected {FORMAT:?}", self.format),
            ));
        }
        for s in &self.sensors {
            s.validate()
                .map_err(|e| StoreError::format(path, format!("sensor {:?}: {e}", s.id)))?;
        }
        if !self.sensors.windows(2).all(|w| w[0].id < w[1].id) {
            return Err(StoreError::format(
                path,
                "sensors are not sorted by unique id",
            ));
        }
        for p in &self.parts {
            crate::model::validate_sensor_id(&p.sensor)
                .map_err(|e| StoreError::format(path, format!("part {}: {e}", p.path)))?;
            if p.path
                != layout::part_rel_path(
                    &p.date,
                    &p.sensor,
                    layout::part_number(&p.path).unwrap_or(u32::MAX),
                )
                || p.date.len() != 10
                || !p.date.bytes().all(|b| b.is_ascii_digit() || b == b'-')
            {
                return Err(StoreError::format(
                    path,
                    format!("bad part path {:?}", p.path),
                ));
            }
        }
        for q in &self.quarantine {
            if layout::part_number(&q.path).map(layout::quarantine_rel_path) != Some(q.path.clone())
            {
                return Err(StoreError::format(
                    path,
                    format!("bad quarantine path {:?}", q.path),
                ));
            }
        }
        Ok(())
    }

    /// The JSON bytes written to disk (pretty, stable field order).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = serde_json::to_vec_pretty(self).expect("manifest serialises");
        v.push(b'\n');
        v
    }
}
