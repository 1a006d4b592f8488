//! A JSON MCAP recording (CONTRACT section 1: `radalign.Sensor`, `Plot`,
//! `PlotBatch`) -> the same plots as ASTERIX datagrams (CAT048 plots,
//! CAT034 north markers), plus the sensor descriptions and the SAC/SIC map
//! that ingesting them needs. For `radalign simulate --format asterix-*`;
//! the wire encoding is `encoder`'s, the file writing `framing`'s.

use std::collections::BTreeMap;

use crate::model::{self, schema_name, PlotBatchMsg, PlotMsg, Sensor};

use super::convert::cat048_from_plot;
use super::encoder::encode_plots;
use super::framing::Datagram;
use super::sensors::SacSicMap;

/// The ASTERIX form of a recording.
#[derive(Debug, Clone)]
pub struct Transcoded {
    /// Sorted by id; the `--sensors` file of the ASTERIX recording.
    pub sensors: Vec<Sensor>,
    /// SAC 0, SIC 1, 2, ... in id order; the `--asterix-map` file.
    pub map: SacSicMap,
    pub datagrams: Vec<Datagram>,
    /// Plots written as CAT048 records.
    pub plots: u64,
    /// Plots CAT048 cannot carry (range of 256 NM or more, a height out of
    /// I048/090's range): left out, counted here, the first one named.
    pub not_encodable: u64,
    pub first_not_encodable: Option<String>,
    /// Plots whose elevation was dropped (CAT048 carries none).
    pub elevations_dropped: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum TranscodeError {
    #[error("MCAP: {0}")]
    Mcap(String),
    #[error("MCAP message {index} ({schema}): {reason}")]
    Message {
        index: u64,
        schema: String,
        reason: String,
    },
    #[error("the recording describes no sensor (radalign.Sensor)")]
    NoSensors,
    #[error("{0}")]
    Map(#[from] super::sensors::MapError),
    #[error("{0}")]
    Encode(#[from] super::convert::EncodeError),
}

/// Reads a whole JSON MCAP recording and encodes its plots as ASTERIX,
/// received at their messages' log times, a north marker per sensor every
/// scan period. Deterministic: same bytes in, same datagrams out.
pub fn transcode_mcap(bytes: &[u8]) -> Result<Transcoded, TranscodeError> {
    let stream =
        mcap::MessageStream::new(bytes).map_err(|e| TranscodeError::Mcap(e.to_string()))?;
    let mut sensors: BTreeMap<String, Sensor> = BTreeMap::new();
    // (sensor id, plot, reception time) in recording order.
    let mut msgs: Vec<(String, PlotMsg, i64, u64)> = Vec::new();
    for (index, m) in stream.enumerate() {
        let m = m.map_err(|e| TranscodeError::Mcap(e.to_string()))?;
        let index = index as u64;
        let schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let bad = |reason: String| TranscodeError::Message {
            index,
            schema: schema.clone(),
            reason,
        };
        let log_time = i64::try_from(m.log_time).map_err(|_| bad("log_time past 2262".into()))?;
        match schema.as_str() {
            schema_name::SENSOR => {
                let s: Sensor = serde_json::from_slice(&m.data).map_err(|e| bad(e.to_string()))?;
                s.validate().map_err(|e| bad(e.to_string()))?;
                sensors.insert(s.id.clone(), s);
            }
            schema_name::PLOT => {
                let p: PlotMsg = serde_json::from_slice(&m.data).map_err(|e| bad(e.to_string()))?;
                let id = p
                    .sensor
                    .clone()
                    .ok_or_else(|| bad("no sensor field".into()))?;
                msgs.push((id, p, log_time, index));
            }
            schema_name::PLOT_BATCH => {
                let b: PlotBatchMsg =
                    serde_json::from_slice(&m.data).map_err(|e| bad(e.to_string()))?;
                for p in b.plots {
                    msgs.push((b.sensor.clone(), p, log_time, index));
                }
            }
            _ => {}
        }
    }
    if sensors.is_empty() {
        return Err(TranscodeError::NoSensors);
    }
    let ids: Vec<&str> = sensors.keys().map(String::as_str).collect();
    let map = SacSicMap::sequential(&ids)?;
    let mut out = Transcoded {
        sensors: sensors.values().cloned().collect(),
        map: map.clone(),
        datagrams: Vec::new(),
        plots: 0,
        not_encodable: 0,
        first_not_encodable: None,
        elevations_dropped: 0,
    };
    let mut plots = Vec::with_capacity(msgs.len());
    for (id, msg, rx, index) in msgs {
        let idx = ids
            .binary_search(&id.as_str())
            .map_err(|_| TranscodeError::Message {
                index,
                schema: schema_name::PLOT.into(),
                reason: format!("plot of sensor {id}, which no radalign.Sensor describes"),
            })?;
        let plot =
            model::plot_from_msg(&msg, &id, idx as u16).map_err(|e| TranscodeError::Message {
                index,
                schema: schema_name::PLOT.into(),
                reason: format!("plot of {id} at {}: {e}", msg.time_ns),
            })?;
        let (sac, sic) = map.code(&id).expect("every described sensor is mapped");
        if let Err(e) = cat048_from_plot(sac, sic, &plot) {
            out.not_encodable += 1;
            out.first_not_encodable
                .get_or_insert_with(|| format!("plot of {id} at {} ns: {e}", plot.time_ns));
            continue;
        }
        out.elevations_dropped += plot.elevation_deg.is_some() as u64;
        plots.push((id, plot, rx));
    }
    out.plots = plots.len() as u64;
    let periods: BTreeMap<String, f64> = out
        .sensors
        .iter()
        .map(|s| (s.id.clone(), s.scan_period_s))
        .collect();
    out.datagrams = encode_plots(map, &periods, &plots)?;
    Ok(out)
}
