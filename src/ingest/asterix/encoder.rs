//! Plots and scan facts -> ASTERIX datagrams, the way a radar head sends
//! them: per sensor, CAT048 records packed into datagrams of at most
//! ~1400 bytes, and a CAT034 north marker with the antenna rotation period
//! once per scan. For `radalign simulate` and the tests; writes no file
//! (see `framing::write_recording`).

use std::collections::BTreeMap;

use crate::model::Plot;

use super::codec::cat034::{self, Cat034Record};
use super::codec::cat048;
use super::codec::BlockWriter;
use super::convert::{cat048_from_plot, EncodeError};
use super::framing::Datagram;
use super::sensors::SacSicMap;
use super::time::time_of_day_of;

/// Largest datagram the encoder fills (an Ethernet MTU less IP/UDP).
pub const DEFAULT_DATAGRAM_LEN: usize = 1400;

struct Open {
    writer: BlockWriter,
    time_ns: i64,
    len: usize,
}

/// Collects plots and north markers into datagrams.
pub struct RecordingEncoder {
    map: SacSicMap,
    max_len: usize,
    open: BTreeMap<String, Open>,
    out: Vec<Datagram>,
}

impl RecordingEncoder {
    pub fn new(map: SacSicMap) -> Self {
        Self::with_datagram_len(map, DEFAULT_DATAGRAM_LEN)
    }

    pub fn with_datagram_len(map: SacSicMap, max_len: usize) -> Self {
        RecordingEncoder {
            map,
            max_len: max_len.max(64),
            open: BTreeMap::new(),
            out: Vec::new(),
        }
    }

    fn code(&self, sensor: &str) -> Result<(u8, u8), EncodeError> {
        self.map
            .code(sensor)
            .ok_or_else(|| EncodeError::UnmappedSensor(sensor.to_string()))
    }

    /// Adds one plot of `sensor`, received at `reception_ns`.
    pub fn plot(
        &mut self,
        sensor: &str,
        plot: &Plot,
        reception_ns: i64,
    ) -> Result<(), EncodeError> {
        let (sac, sic) = self.code(sensor)?;
        let rec = cat048_from_plot(sac, sic, plot)?;
        let mut bytes = Vec::with_capacity(32);
        cat048::encode_record(&rec, &mut bytes);
        let full = self
            .open
            .get(sensor)
            .is_some_and(|o| o.len + bytes.len() > self.max_len);
        if full {
            self.flush(sensor);
        }
        let o = self.open.entry(sensor.to_string()).or_insert_with(|| Open {
            writer: BlockWriter::new(cat048::CATEGORY, usize::MAX),
            time_ns: reception_ns,
            len: 3,
        });
        o.writer.push_with(|v| v.extend_from_slice(&bytes));
        o.len += bytes.len();
        o.time_ns = o.time_ns.max(reception_ns);
        Ok(())
    }

    /// A north marker of `sensor` at `time_ns` stating its rotation period;
    /// the sensor's open datagram is sent first.
    pub fn north_marker(
        &mut self,
        sensor: &str,
        time_ns: i64,
        period_s: f64,
    ) -> Result<(), EncodeError> {
        let (sac, sic) = self.code(sensor)?;
        let p = (period_s * 128.0).round();
        if !(1.0..=u16::MAX as f64).contains(&p) {
            return Err(EncodeError::NotEncodable {
                field: "scan_period_s",
                value: period_s.to_string(),
            });
        }
        self.flush(sensor);
        let rec = Cat034Record {
            source: Some((sac, sic)),
            message_type: Some(cat034::message_type::NORTH_MARKER),
            time_of_day: Some(time_of_day_of(time_ns)),
            antenna_rotation_period: Some(p as u16),
            ..Cat034Record::default()
        };
        self.out.push(Datagram {
            time_ns,
            topic: topic(sensor),
            bytes: super::codec::encode_cat034(&[rec]),
        });
        Ok(())
    }

    /// Sends the open datagram of `sensor`, if any.
    pub fn flush(&mut self, sensor: &str) {
        if let Some(mut o) = self.open.remove(sensor) {
            self.out.push(Datagram {
                time_ns: o.time_ns,
                topic: topic(sensor),
                bytes: o.writer.finish(),
            });
        }
    }

    /// All datagrams, stably sorted by time.
    pub fn finish(mut self) -> Vec<Datagram> {
        let open: Vec<String> = self.open.keys().cloned().collect();
        for s in open {
            self.flush(&s);
        }
        self.out.sort_by_key(|d| d.time_ns);
        self.out
    }
}

/// A whole recording at once: `plots` as (sensor id, plot, reception
/// time) in reception order, and a north marker for each sensor with a
/// period in `scan_periods` every period from its first plot's time on
/// (up to its last plot), sent before the plots that follow it.
pub fn encode_plots(
    map: SacSicMap,
    scan_periods: &BTreeMap<String, f64>,
    plots: &[(String, Plot, i64)],
) -> Result<Vec<Datagram>, EncodeError> {
    // (first, last) plot time per sensor with a known period.
    let mut span: BTreeMap<&str, (i64, i64)> = BTreeMap::new();
    for (id, p, _) in plots {
        if scan_periods.contains_key(id) {
            let e = span.entry(id).or_insert((p.time_ns, p.time_ns));
            e.0 = e.0.min(p.time_ns);
            e.1 = e.1.max(p.time_ns);
        }
    }
    let mut markers: Vec<(i64, &str, f64)> = Vec::new();
    for (&id, &(first, last)) in &span {
        let period = scan_periods[id];
        if !(period > 0.0 && period.is_finite()) {
            return Err(EncodeError::NotEncodable {
                field: "scan_period_s",
                value: period.to_string(),
            });
        }
        let step = (period * 1e9).round() as i64;
        let mut t = first;
        while t <= last {
            markers.push((t, id, period));
            t += step.max(1);
        }
    }
    markers.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.cmp(b.1)));
    let mut enc = RecordingEncoder::new(map);
    let mut next = 0;
    for (id, p, rx) in plots {
        while next < markers.len() && markers[next].0 <= p.time_ns {
            let (t, mid, period) = markers[next];
            enc.north_marker(mid, t, period)?;
            next += 1;
        }
        enc.plot(id, p, *rx)?;
    }
    Ok(enc.finish())
}

fn topic(sensor: &str) -> String {
    format!("/asterix/{sensor}")
}
