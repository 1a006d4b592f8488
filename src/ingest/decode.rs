//! Message decoding: channel resolution (sequential, in file order) and
//! JSON decoding plus field validation of one unit's messages (pure, run in
//! parallel). Nothing here touches the store.

use super::source::Records;
use crate::model::{self, schema_name, Plot, PlotBatchMsg, PlotMsg, Sensor};
use mcap::records::{op, Record};
use std::collections::BTreeMap;

/// What a channel carries, as far as radalign cares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Sensor,
    Plot,
    Batch,
    /// Another schema name: skipped and counted.
    Other,
}

/// A message to decode: its position and how.
#[derive(Debug, Clone)]
pub(crate) struct MsgRef {
    pub index: u64,
    pub span: usize,
    pub log_time: u64,
    pub channel: u16,
    /// `Err` = quarantine the message with this reason.
    pub kind: Result<Kind, String>,
}

#[derive(Debug, Clone)]
struct ChannelInfo {
    topic: String,
    schema_id: u16,
    message_encoding: String,
}

/// Schemas and channels seen so far in a file.
#[derive(Debug, Default)]
pub(crate) struct Channels {
    schemas: BTreeMap<u16, (String, String)>,
    channels: BTreeMap<u16, ChannelInfo>,
}

impl Channels {
    pub fn topic(&self, id: u16) -> Option<&str> {
        self.channels.get(&id).map(|c| c.topic.as_str())
    }

    fn classify(&self, channel: u16) -> Result<Kind, String> {
        let Some(ch) = self.channels.get(&channel) else {
            return Err(format!("message on undefined channel {channel}"));
        };
        let Some((name, encoding)) = self.schemas.get(&ch.schema_id) else {
            if ch.schema_id == 0 {
                return Ok(Kind::Other);
            }
            return Err(format!(
                "channel {} refers to undefined schema {}",
                ch.topic, ch.schema_id
            ));
        };
        let kind = match name.as_str() {
            schema_name::SENSOR => Kind::Sensor,
            schema_name::PLOT => Kind::Plot,
            schema_name::PLOT_BATCH => Kind::Batch,
            _ => return Ok(Kind::Other),
        };
        if ch.message_encoding != "json" {
            return Err(format!(
                "channel {} ({name}) has message encoding {:?}, expected \"json\"",
                ch.topic, ch.message_encoding
            ));
        }
        if encoding != "jsonschema" {
            return Err(format!(
                "schema {name} has encoding {encoding:?}, expected \"jsonschema\""
            ));
        }
        Ok(kind)
    }

    /// Walks a unit's records in order: applies schema and channel records
    /// and lists the messages with their kind. `next_index` numbers the
    /// messages of the file. Records that do not parse become quarantined
    /// messages when they are messages, and are reported otherwise.
    pub fn resolve(
        &mut self,
        recs: &Records,
        next_index: &mut u64,
        bad_records: &mut Vec<(usize, String)>,
    ) -> Vec<MsgRef> {
        let mut out = Vec::new();
        for i in 0..recs.len() {
            let (opcode, body) = recs.get(i);
            match mcap::parse_record(opcode, body) {
                Ok(Record::Schema { header, .. }) => {
                    self.schemas.insert(header.id, (header.name, header.encoding));
                }
                Ok(Record::Channel(c)) => {
                    self.channels.insert(
                        c.id,
                        ChannelInfo {
                            topic: c.topic,
                            schema_id: c.schema_id,
                            message_encoding: c.message_encoding,
                        },
                    );
                }
                Ok(Record::Message { header, .. }) => {
                    out.push(MsgRef {
                        index: *next_index,
                        span: i,
                        log_time: header.log_time,
                        channel: header.channel_id,
                        kind: self.classify(header.channel_id),
                    });
                    *next_index += 1;
                }
                Ok(_) => {}
                Err(e) if opcode == op::MESSAGE => {
                    out.push(MsgRef {
                        index: *next_index,
                        span: i,
                        log_time: 0,
                        channel: u16::MAX,
                        kind: Err(format!("unreadable message record: {e}")),
                    });
                    *next_index += 1;
                }
                Err(e) => bad_records.push((i, format!("unreadable record (opcode {opcode:#04x}): {e}"))),
            }
        }
        out
    }
}

/// The payload of a message record (after its 22-byte header).
pub(crate) fn payload(body: &[u8]) -> &[u8] {
    body.get(22..).unwrap_or(&[])
}

/// Plot times further than this from their message's log time are
/// implausible (when the recording sets log times at all).
pub const WINDOW_NS: i64 = 86_400_000_000_000;
/// Plot times must lie in [1970-01-01, 2200-01-01).
pub const MAX_TIME_NS: i64 = 7_258_118_400_000_000_000;

/// A decoded message.
#[derive(Debug)]
pub(crate) enum Decoded {
    Skipped,
    Bad(String),
    Sensor(Sensor),
    /// One sensor's plots; the `sensor` field of each `Plot` is not yet set.
    Plots {
        sensor: String,
        plots: Vec<Result<Plot, String>>,
    },
}

fn check_time(p: &PlotMsg, log_time: u64) -> Result<(), String> {
    let t = p.time_ns;
    if !(0..MAX_TIME_NS).contains(&t) {
        return Err(format!(
            "time_ns {t} outside the plausible window [1970-01-01, 2200-01-01)"
        ));
    }
    if log_time != 0 {
        let lt = i64::try_from(log_time).unwrap_or(i64::MAX);
        if t.abs_diff(lt) > WINDOW_NS as u64 {
            return Err(format!(
                "time_ns {t} is more than 1 day from the message log_time {log_time}"
            ));
        }
    }
    Ok(())
}

fn plot_of(p: &PlotMsg, sensor: &str, log_time: u64) -> Result<Plot, String> {
    check_time(p, log_time)?;
    model::plot_from_msg(p, sensor, 0).map_err(|e| e.to_string())
}

/// Decodes one message (pure: safe to run in parallel).
pub(crate) fn decode(kind: &Result<Kind, String>, body: &[u8], log_time: u64) -> Decoded {
    let kind = match kind {
        Ok(k) => *k,
        Err(reason) => return Decoded::Bad(reason.clone()),
    };
    let data = payload(body);
    match kind {
        Kind::Other => Decoded::Skipped,
        Kind::Sensor => match serde_json::from_slice::<Sensor>(data) {
            Err(e) => Decoded::Bad(format!("invalid radalign.Sensor JSON: {e}")),
            Ok(s) => match s.validate() {
                Ok(()) => Decoded::Sensor(s),
                Err(e) => Decoded::Bad(format!("invalid sensor: {e}")),
            },
        },
        Kind::Plot => match serde_json::from_slice::<PlotMsg>(data) {
            Err(e) => Decoded::Bad(format!("invalid radalign.Plot JSON: {e}")),
            Ok(p) => {
                let Some(sensor) = p.sensor.clone() else {
                    return Decoded::Bad("radalign.Plot without a sensor field".into());
                };
                if let Err(e) = model::validate_sensor_id(&sensor) {
                    return Decoded::Bad(e.to_string());
                }
                let plot = plot_of(&p, &sensor, log_time);
                Decoded::Plots {
                    sensor,
                    plots: vec![plot],
                }
            }
        },
        Kind::Batch => match serde_json::from_slice::<PlotBatchMsg>(data) {
            Err(e) => Decoded::Bad(format!("invalid radalign.PlotBatch JSON: {e}")),
            Ok(b) => {
                if let Err(e) = model::validate_sensor_id(&b.sensor) {
                    return Decoded::Bad(e.to_string());
                }
                let plots = b
                    .plots
                    .iter()
                    .map(|p| match &p.sensor {
                        Some(s) if *s != b.sensor => Err(format!(
                            "plot in a batch of sensor {:?} names sensor {s:?}",
                            b.sensor
                        )),
                        _ => plot_of(p, &b.sensor, log_time),
                    })
                    .collect();
                Decoded::Plots {
                    sensor: b.sensor,
                    plots,
                }
            }
        },
    }
}
