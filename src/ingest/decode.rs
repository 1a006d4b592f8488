//! Message decoding: channel resolution (sequential, in file order) and
//! JSON decoding plus field validation of one unit's messages (pure, run in
//! parallel). Nothing here touches the store.

use super::source::Records;
use crate::model::{self, schema_name, Plot, PlotMsg, Sensor};
use mcap::records::{op, Record};
use serde::Deserialize;
use std::borrow::Cow;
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
    pub(crate) fn topic(&self, id: u16) -> Option<&str> {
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
    pub(crate) fn resolve(
        &mut self,
        recs: &Records,
        next_index: &mut u64,
        bad_records: &mut Vec<(usize, String)>,
    ) -> Vec<MsgRef> {
        let mut out = Vec::new();
        for i in 0..recs.len() {
            let (opcode, body) = recs.get(i);
            match parse_record(opcode, body) {
                Ok(Record::Schema { header, .. }) => {
                    self.schemas
                        .insert(header.id, (header.name, header.encoding));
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
                Err(e) => {
                    bad_records.push((i, format!("unreadable record (opcode {opcode:#04x}): {e}")))
                }
            }
        }
        out
    }
}

/// `mcap::parse_record` behind `check_lengths`: what every reader of
/// untrusted records in ingest calls.
pub(crate) fn parse_record(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    check_lengths(opcode, body)?;
    mcap::parse_record(opcode, body).map_err(|e| e.to_string())
}

/// Walks the length prefixes of a schema or channel record and refuses one
/// that runs past the record: the mcap crate's parser reserves what a
/// prefix claims before it reads (a 50-byte record claiming a 2 GiB name).
fn check_lengths(opcode: u8, body: &[u8]) -> Result<(), &'static str> {
    struct Walk<'a> {
        body: &'a [u8],
        at: usize,
    }
    impl Walk<'_> {
        fn skip(&mut self, n: usize, end: usize) -> Result<(), &'static str> {
            if end - self.at < n {
                return Err("a length field runs past the end of the record");
            }
            self.at += n;
            Ok(())
        }
        fn u32(&mut self, end: usize) -> Result<usize, &'static str> {
            let at = self.at;
            self.skip(4, end)?;
            Ok(u32::from_le_bytes(self.body[at..at + 4].try_into().expect("4 bytes")) as usize)
        }
        /// A u32 length and that many bytes (string or byte array).
        fn prefixed(&mut self, end: usize) -> Result<(), &'static str> {
            let n = self.u32(end)?;
            self.skip(n, end)
        }
    }
    let mut w = Walk { body, at: 0 };
    let end = body.len();
    match opcode {
        op::SCHEMA => {
            w.skip(2, end)?;
            w.prefixed(end)?;
            w.prefixed(end)?;
            w.prefixed(end)
        }
        op::CHANNEL => {
            w.skip(4, end)?;
            w.prefixed(end)?;
            w.prefixed(end)?;
            let map_len = w.u32(end)?;
            let map_end = w.at.checked_add(map_len).filter(|&e| e <= end);
            let map_end = map_end.ok_or("a length field runs past the end of the record")?;
            while w.at < map_end {
                w.prefixed(map_end)?;
                w.prefixed(map_end)?;
            }
            Ok(())
        }
        _ => Ok(()),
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

/// A validated sensor id held inline (ids are at most 32 ASCII bytes), so
/// that decoding a message does not allocate for it.
#[derive(Clone, Copy)]
pub(crate) struct SensorId {
    len: u8,
    buf: [u8; 32],
}

impl SensorId {
    /// An error unless `id` passes `model::validate_sensor_id`.
    fn new(id: &str) -> Result<SensorId, String> {
        model::validate_sensor_id(id).map_err(|e| e.to_string())?;
        let mut buf = [0u8; 32];
        buf[..id.len()].copy_from_slice(id.as_bytes());
        Ok(SensorId {
            len: id.len() as u8,
            buf,
        })
    }
    pub(crate) fn as_str(&self) -> &str {
        std::str::from_utf8(&self.buf[..self.len as usize]).expect("validated ASCII")
    }
}

impl std::fmt::Debug for SensorId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl PartialEq<&str> for SensorId {
    fn eq(&self, o: &&str) -> bool {
        self.as_str() == *o
    }
}

/// The plots of one message: one (`radalign.Plot`) or many (a batch),
/// each validated or with the reason it is not.
#[derive(Debug)]
pub(crate) enum Plots {
    One(Result<Plot, String>),
    Many(Vec<Result<Plot, String>>),
}

impl Plots {
    pub(crate) fn len(&self) -> usize {
        match self {
            Plots::One(_) => 1,
            Plots::Many(v) => v.len(),
        }
    }
}

impl IntoIterator for Plots {
    type Item = Result<Plot, String>;
    type IntoIter = std::iter::Chain<
        std::option::IntoIter<Result<Plot, String>>,
        std::vec::IntoIter<Result<Plot, String>>,
    >;
    fn into_iter(self) -> Self::IntoIter {
        match self {
            Plots::One(p) => Some(p).into_iter().chain(Vec::new()),
            Plots::Many(v) => None.into_iter().chain(v),
        }
    }
}

/// A decoded message.
#[derive(Debug)]
pub(crate) enum Decoded {
    Skipped,
    Bad(String),
    Sensor(Sensor),
    /// One sensor's plots; the `sensor` field of each `Plot` is not yet set.
    Plots {
        sensor: SensorId,
        plots: Plots,
    },
    /// A valid batch of `plots` plots too large to hold decoded: decode it
    /// again with `decode_batch` where its plots are consumed.
    Streamed {
        sensor: SensorId,
        plots: usize,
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

/// `model::PlotMsg` with borrowed strings: the same fields and defaults,
/// without three allocations per plot.
#[derive(Debug, Deserialize)]
struct PlotWire<'a> {
    #[serde(default, borrow)]
    sensor: Option<Cow<'a, str>>,
    time_ns: i64,
    range_m: f64,
    azimuth_deg: f64,
    #[serde(default)]
    height_m: Option<f64>,
    #[serde(default)]
    elevation_deg: Option<f64>,
    #[serde(default, borrow)]
    mode3a: Option<Cow<'a, str>>,
    #[serde(default, borrow)]
    mode_s: Option<Cow<'a, str>>,
}

/// `model::PlotBatchMsg`, decoded in one pass: once the batch's sensor is
/// known, each plot is validated as it is read and handed to a sink, so a
/// batch is never held in its wire form. A batch whose `plots` come before
/// its `sensor` (legal JSON, never written by radalign) takes a two-pass
/// path with the same results.
struct BatchSeed<'k> {
    log_time: u64,
    sink: &'k mut dyn FnMut(Result<Plot, String>),
}

#[derive(Deserialize)]
#[serde(field_identifier, rename_all = "lowercase")]
enum BatchField {
    Sensor,
    Plots,
    #[serde(other)]
    Other,
}

impl<'de> serde::de::DeserializeSeed<'de> for BatchSeed<'_> {
    type Value = String;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<String, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> serde::de::Visitor<'de> for BatchSeed<'_> {
    type Value = String;
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("struct PlotBatchMsg")
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<String, A::Error> {
        use serde::de::Error;
        let mut sensor: Option<String> = None;
        let mut seen_plots = false;
        let mut early: Option<Vec<PlotWire<'de>>> = None;
        while let Some(key) = map.next_key::<BatchField>()? {
            match key {
                BatchField::Sensor if sensor.is_some() => {
                    return Err(A::Error::duplicate_field("sensor"))
                }
                BatchField::Plots if seen_plots => return Err(A::Error::duplicate_field("plots")),
                BatchField::Sensor => sensor = Some(map.next_value::<Cow<str>>()?.into_owned()),
                BatchField::Plots => {
                    seen_plots = true;
                    match &sensor {
                        Some(s) => map.next_value_seed(PlotsSeed {
                            sensor: s,
                            log_time: self.log_time,
                            sink: &mut *self.sink,
                        })?,
                        None => early = Some(map.next_value()?),
                    }
                }
                BatchField::Other => {
                    map.next_value::<serde::de::IgnoredAny>()?;
                }
            }
        }
        let sensor = sensor.ok_or_else(|| A::Error::missing_field("sensor"))?;
        if !seen_plots {
            return Err(A::Error::missing_field("plots"));
        }
        for w in early.iter().flatten() {
            (self.sink)(batch_plot(w, &sensor, self.log_time));
        }
        Ok(sensor)
    }
}

/// The `plots` array of a batch whose sensor is known.
struct PlotsSeed<'s, 'k> {
    sensor: &'s str,
    log_time: u64,
    sink: &'k mut dyn FnMut(Result<Plot, String>),
}

impl<'de> serde::de::DeserializeSeed<'de> for PlotsSeed<'_, '_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> serde::de::Visitor<'de> for PlotsSeed<'_, '_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a sequence of plots")
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        while let Some(w) = seq.next_element::<PlotWire<'de>>()? {
            (self.sink)(batch_plot(&w, self.sensor, self.log_time));
        }
        Ok(())
    }
}

/// Decodes a `radalign.PlotBatch` payload, handing each plot (validated, or
/// the reason it is not) to `sink` in order. On `Err` the whole message is
/// bad, and `sink` may have seen some of its plots: a caller that acts on
/// them runs a first pass with a sink that only counts.
pub(crate) fn decode_batch(
    data: &[u8],
    log_time: u64,
    sink: &mut dyn FnMut(Result<Plot, String>),
) -> Result<SensorId, String> {
    let mut de = serde_json::Deserializer::from_slice(data);
    let sensor = serde::de::DeserializeSeed::deserialize(BatchSeed { log_time, sink }, &mut de)
        .and_then(|s| de.end().map(|()| s))
        .map_err(|e| format!("invalid radalign.PlotBatch JSON: {e}"))?;
    SensorId::new(&sensor)
}

/// Batches larger than this are not decoded in the parallel phase (their
/// plots would all be held at once): the parallel phase only validates and
/// counts them, and the sequential phase decodes them again straight into
/// the store's spill.
pub(crate) const STREAMED_BATCH_BYTES: usize = 4 << 20;

/// One plot of a batch: it may repeat the batch's sensor, not name another.
fn batch_plot(w: &PlotWire, sensor: &str, log_time: u64) -> Result<Plot, String> {
    match &w.sensor {
        Some(s) if *s != sensor => Err(format!(
            "plot in a batch of sensor {sensor:?} names sensor {s:?}"
        )),
        _ => plot_of(w, sensor, log_time),
    }
}

/// Validates with `model::plot_from_msg` (numbers, then codes, in its order).
fn plot_of(w: &PlotWire, sensor: &str, log_time: u64) -> Result<Plot, String> {
    let m = PlotMsg {
        sensor: None,
        time_ns: w.time_ns,
        range_m: w.range_m,
        azimuth_deg: w.azimuth_deg,
        height_m: w.height_m,
        elevation_deg: w.elevation_deg,
        mode3a: None,
        mode_s: None,
    };
    check_time(&m, log_time)?;
    let mut p = model::plot_from_msg(&m, sensor, 0).map_err(|e| e.to_string())?;
    p.mode3a = w
        .mode3a
        .as_deref()
        .map(model::parse_mode3a)
        .transpose()
        .map_err(|e| e.to_string())?;
    p.mode_s = w
        .mode_s
        .as_deref()
        .map(model::parse_mode_s)
        .transpose()
        .map_err(|e| e.to_string())?;
    Ok(p)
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
        Kind::Plot => match serde_json::from_slice::<PlotWire>(data) {
            Err(e) => Decoded::Bad(format!("invalid radalign.Plot JSON: {e}")),
            Ok(p) => {
                let Some(sensor) = p.sensor.as_deref() else {
                    return Decoded::Bad("radalign.Plot without a sensor field".into());
                };
                let id = match SensorId::new(sensor) {
                    Ok(id) => id,
                    Err(e) => return Decoded::Bad(e),
                };
                Decoded::Plots {
                    sensor: id,
                    plots: Plots::One(plot_of(&p, sensor, log_time)),
                }
            }
        },
        Kind::Batch if data.len() > STREAMED_BATCH_BYTES => {
            let mut plots = 0usize;
            match decode_batch(data, log_time, &mut |_| plots += 1) {
                Ok(sensor) => Decoded::Streamed { sensor, plots },
                Err(e) => Decoded::Bad(e),
            }
        }
        Kind::Batch => {
            let mut plots = Vec::new();
            match decode_batch(data, log_time, &mut |p| plots.push(p)) {
                Ok(sensor) => Decoded::Plots {
                    sensor,
                    plots: Plots::Many(plots),
                },
                Err(e) => Decoded::Bad(e),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(t: i64) -> PlotMsg {
        PlotMsg {
            sensor: Some("R1".into()),
            time_ns: t,
            range_m: 10.0,
            azimuth_deg: 1.0,
            height_m: None,
            elevation_deg: None,
            mode3a: None,
            mode_s: None,
        }
    }

    #[test]
    fn time_window_edges() {
        let lt = 1_767_225_600_000_000_000u64;
        let l = lt as i64;
        assert!(check_time(&msg(l + WINDOW_NS), lt).is_ok());
        assert!(check_time(&msg(l - WINDOW_NS), lt).is_ok());
        assert!(check_time(&msg(l + WINDOW_NS + 1), lt).is_err());
        assert!(check_time(&msg(l - WINDOW_NS - 1), lt).is_err());
        // Without log times only the absolute window applies.
        assert!(check_time(&msg(0), 0).is_ok());
        assert!(check_time(&msg(MAX_TIME_NS - 1), 0).is_ok());
        assert!(check_time(&msg(MAX_TIME_NS), 0).is_err());
        assert!(check_time(&msg(-1), 0).is_err());
        // A log time beyond i64 must not wrap.
        assert!(check_time(&msg(l), u64::MAX).is_err());
    }

    #[test]
    fn length_prefixes_are_checked_before_parsing() {
        let schema = |name_len: u32, name: &[u8]| {
            let mut b = 3u16.to_le_bytes().to_vec();
            b.extend_from_slice(&name_len.to_le_bytes());
            b.extend_from_slice(name);
            b.extend_from_slice(&10u32.to_le_bytes());
            b.extend_from_slice(b"jsonschema");
            b.extend_from_slice(&2u32.to_le_bytes());
            b.extend_from_slice(b"{}");
            b
        };
        assert_eq!(check_lengths(op::SCHEMA, &schema(3, b"abc")), Ok(()));
        assert!(mcap::parse_record(op::SCHEMA, &schema(3, b"abc")).is_ok());
        assert!(check_lengths(op::SCHEMA, &schema(0x8888_8888, b"abc")).is_err());
        assert!(check_lengths(op::SCHEMA, &schema(3, b"abc")[..20]).is_err());
        let channel = |map: &[u8], map_len: u32| {
            let mut b = [1u16.to_le_bytes(), 3u16.to_le_bytes()].concat();
            for s in ["/t", "json"] {
                b.extend_from_slice(&(s.len() as u32).to_le_bytes());
                b.extend_from_slice(s.as_bytes());
            }
            b.extend_from_slice(&map_len.to_le_bytes());
            b.extend_from_slice(map);
            b
        };
        let entry: Vec<u8> = [&1u32.to_le_bytes()[..], b"k", &1u32.to_le_bytes(), b"v"].concat();
        assert_eq!(check_lengths(op::CHANNEL, &channel(&entry, 10)), Ok(()));
        assert!(mcap::parse_record(op::CHANNEL, &channel(&entry, 10)).is_ok());
        assert!(check_lengths(op::CHANNEL, &channel(&entry, 11)).is_err());
        assert!(
            check_lengths(op::CHANNEL, &channel(&entry, 9)).is_err(),
            "entry past the map"
        );
        assert_eq!(check_lengths(op::MESSAGE, &[]), Ok(()));
    }

    #[test]
    fn batch_field_order_and_malformed_batches() {
        let body = |json: &str| {
            let mut b = vec![0u8; 22];
            b.extend_from_slice(json.as_bytes());
            b
        };
        let plots = r#"[{"time_ns":5,"range_m":1.0,"azimuth_deg":2.0,"mode3a":"1234"},{"sensor":"R2","time_ns":6,"range_m":1.0,"azimuth_deg":2.0},{"time_ns":7,"range_m":1.0,"azimuth_deg":400.0}]"#;
        let show = |d: Decoded| format!("{d:?}");
        // The one-pass path (sensor first) and the two-pass path agree,
        // unknown fields are ignored either way.
        let first = decode(
            &Ok(Kind::Batch),
            &body(&format!(
                r#"{{"sensor":"R1","x":[1,{{}}],"plots":{plots}}}"#
            )),
            0,
        );
        let last = decode(
            &Ok(Kind::Batch),
            &body(&format!(r#"{{"plots":{plots},"x":null,"sensor":"R1"}}"#)),
            0,
        );
        assert!(matches!(first, Decoded::Plots { .. }), "{first:?}");
        assert_eq!(show(first), show(last));
        for (json, why) in [
            (r#"{"plots":[]}"#.to_string(), "missing field `sensor`"),
            (r#"{"sensor":"R1"}"#.to_string(), "missing field `plots`"),
            (
                r#"{"sensor":"R1","sensor":"R2","plots":[]}"#.to_string(),
                "duplicate field `sensor`",
            ),
            (
                format!(r#"{{"sensor":"R1","plots":{plots},"plots":[]}}"#),
                "duplicate field `plots`",
            ),
            (r#"{"sensor":"R1","plots":[]} x"#.to_string(), "trailing"),
            (
                r#"{"sensor":"R1","plots":[{"time_ns":1}]}"#.to_string(),
                "range_m",
            ),
            (r#"["R1",[]]"#.to_string(), "invalid type"),
        ] {
            let d = decode(&Ok(Kind::Batch), &body(&json), 0);
            assert!(
                matches!(&d, Decoded::Bad(r) if r.starts_with("invalid radalign.PlotBatch JSON") && r.contains(why)),
                "{json}: {d:?}"
            );
        }
    }

    #[test]
    fn batch_plots_must_match_the_batch_sensor() {
        let body = |json: &str| {
            let mut b = vec![0u8; 22];
            b.extend_from_slice(json.as_bytes());
            b
        };
        let d = decode(
            &Ok(Kind::Batch),
            &body(
                r#"{"sensor":"R1","plots":[{"time_ns":5,"range_m":1.0,"azimuth_deg":2.0},{"sensor":"R2","time_ns":6,"range_m":1.0,"azimuth_deg":2.0},{"time_ns":7,"range_m":-1.0,"azimuth_deg":2.0}]}"#,
            ),
            0,
        );
        let Decoded::Plots { sensor, plots } = d else {
            panic!("{d:?}")
        };
        assert_eq!(sensor, "R1");
        let plots: Vec<_> = plots.into_iter().collect();
        assert!(plots[0].is_ok());
        assert!(plots[1].as_ref().unwrap_err().contains("names sensor"));
        assert!(plots[2].as_ref().unwrap_err().contains("range_m"));
        let d = decode(&Ok(Kind::Batch), &body(r#"{"sensor":"a b","plots":[]}"#), 0);
        assert!(matches!(d, Decoded::Bad(r) if r.contains("sensor id")));
        assert!(matches!(
            decode(&Ok(Kind::Other), &body("garbage"), 0),
            Decoded::Skipped
        ));
        // A record too short to hold a message header has no payload.
        assert!(matches!(
            decode(&Ok(Kind::Plot), &[1, 2, 3], 0),
            Decoded::Bad(_)
        ));
    }

    proptest::proptest! {
        /// The borrowed wire form decodes and validates exactly as
        /// `model::PlotMsg` + `model::plot_from_msg` would.
        #[test]
        fn wire_path_equals_model_path(
            t in -10i64..2_000_000_000_000_000_000,
            r in -10.0f64..1e6,
            a in -1.0f64..400.0,
            h in proptest::option::of(-2000.0f64..40_000.0),
            e in proptest::option::of(-100.0f64..100.0),
            m3a in proptest::option::of("[0-9]{3,5}"),
            ms in proptest::option::of("[0-9A-Ga-g]{5,7}"),
            escaped in proptest::bool::ANY,
        ) {
            let id = "R1";
            let p = PlotMsg {
                sensor: Some(id.into()),
                time_ns: t,
                range_m: r,
                azimuth_deg: a,
                height_m: h,
                elevation_deg: e,
                mode3a: m3a,
                mode_s: ms,
            };
            let mut json = serde_json::to_string(&p).unwrap();
            if escaped {
                // An escaped id must decode to the same string.
                json = json.replacen("\"R1\"", "\"\\u00521\"", 1);
            }
            let mut body = vec![0u8; 22];
            body.extend_from_slice(json.as_bytes());
            let want = check_time(&p, 0).and_then(|()| model::plot_from_msg(&p, id, 0).map_err(|e| e.to_string()));
            match decode(&Ok(Kind::Plot), &body, 0) {
                Decoded::Plots { sensor, plots } => {
                    proptest::prop_assert_eq!(sensor.as_str(), id);
                    let plots: Vec<_> = plots.into_iter().collect();
                    proptest::prop_assert_eq!(plots.len(), 1);
                    proptest::prop_assert_eq!(&plots[0], &want);
                }
                d => proptest::prop_assert!(false, "{:?}", d),
            }
        }
    }
}
