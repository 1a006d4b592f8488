//! Writes radalign recordings with the mcap crate's `Writer`: the fixtures
//! of the ingest tests and the benchmark (and a reference for producers).
//! Compression level and threads are pinned so a fixture is the same bytes
//! on every machine.

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions, Writer};
use radalign::model::{schema_name, PlotBatchMsg, PlotMsg, Sensor};
use std::collections::BTreeMap;
use std::io::{Cursor, Seek, Write};

/// Container options of a fixture.
#[derive(Debug, Clone, Copy)]
pub struct FixtureOptions {
    pub compression: Option<Compression>,
    /// Target uncompressed chunk size; `None` writes no chunks at all.
    pub chunk_size: Option<u64>,
    /// Write the summary section (schemas, channels, statistics, indexes).
    pub summary: bool,
}

impl Default for FixtureOptions {
    fn default() -> Self {
        FixtureOptions {
            compression: Some(Compression::Zstd),
            chunk_size: Some(64 * 1024),
            summary: true,
        }
    }
}

/// A recording being written.
pub struct Fixture<W: Write + Seek> {
    w: Writer<W>,
    sensors: u16,
    plots: u16,
    batches: u16,
    seq: u32,
    channels: BTreeMap<String, u16>,
}

impl Fixture<Cursor<Vec<u8>>> {
    /// A recording in memory.
    pub fn in_memory(opts: FixtureOptions) -> Self {
        Fixture::new(Cursor::new(Vec::new()), opts)
    }
    /// Finishes and returns the bytes.
    pub fn into_bytes(mut self) -> Vec<u8> {
        self.w.finish().expect("finish MCAP");
        self.w.into_inner().into_inner()
    }
}

impl<W: Write + Seek> Fixture<W> {
    pub fn new(out: W, opts: FixtureOptions) -> Self {
        let o = WriteOptions::new()
            .compression(opts.compression)
            .compression_level(3)
            .compression_threads(0)
            .chunk_size(opts.chunk_size)
            .use_chunks(opts.chunk_size.is_some())
            .emit_summary_records(opts.summary)
            .emit_summary_offsets(opts.summary)
            .emit_statistics(opts.summary)
            .emit_message_indexes(opts.summary)
            .emit_chunk_indexes(opts.summary);
        let mut w = Writer::with_options(out, o).expect("MCAP writer");
        let schema = |w: &mut Writer<W>, name: &str| {
            w.add_schema(name, "jsonschema", b"{}").expect("schema")
        };
        let (s, p, b) = (
            schema(&mut w, schema_name::SENSOR),
            schema(&mut w, schema_name::PLOT),
            schema(&mut w, schema_name::PLOT_BATCH),
        );
        let none = BTreeMap::new();
        let sensors = w
            .add_channel(s, "/sensors", "json", &none)
            .expect("channel");
        let plots = w
            .add_channel(p, "/radar/plots", "json", &none)
            .expect("channel");
        let batches = w
            .add_channel(b, "/radar/batches", "json", &none)
            .expect("channel");
        Fixture {
            w,
            sensors,
            plots,
            batches,
            seq: 0,
            channels: BTreeMap::new(),
        }
    }

    fn put(&mut self, channel: u16, log_time: u64, data: &[u8]) {
        self.seq += 1;
        let h = MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time,
            publish_time: log_time,
        };
        self.w
            .write_to_known_channel(&h, data)
            .expect("write message");
    }

    pub fn sensor(&mut self, s: &Sensor, log_time: u64) {
        let data = serde_json::to_vec(s).expect("sensor JSON");
        self.put(self.sensors, log_time, &data);
    }

    pub fn plot(&mut self, p: &PlotMsg, log_time: u64) {
        let data = serde_json::to_vec(p).expect("plot JSON");
        self.put(self.plots, log_time, &data);
    }

    pub fn batch(&mut self, b: &PlotBatchMsg, log_time: u64) {
        let data = serde_json::to_vec(b).expect("batch JSON");
        self.put(self.batches, log_time, &data);
    }

    /// Raw bytes on the plot channel (malformed input).
    pub fn raw_plot(&mut self, data: &[u8], log_time: u64) {
        self.put(self.plots, log_time, data);
    }

    /// A message on a channel of another schema name (to be skipped).
    pub fn other(&mut self, schema: &str, data: &[u8], log_time: u64) {
        let ch = match self.channels.get(schema) {
            Some(&c) => c,
            None => {
                let s = self
                    .w
                    .add_schema(schema, "jsonschema", b"{}")
                    .expect("schema");
                let c = self
                    .w
                    .add_channel(s, &format!("/other/{schema}"), "json", &BTreeMap::new())
                    .expect("channel");
                self.channels.insert(schema.to_string(), c);
                c
            }
        };
        self.put(ch, log_time, data);
    }

    /// Ends the current chunk.
    pub fn flush(&mut self) {
        self.w.flush().expect("flush");
    }

    pub fn finish(mut self) -> W {
        self.w.finish().expect("finish MCAP");
        self.w.into_inner()
    }
}

/// A plausible sensor description.
pub fn sensor(id: &str, lat_deg: f64, lon_deg: f64) -> Sensor {
    Sensor {
        id: id.to_string(),
        name: None,
        lat_deg,
        lon_deg,
        alt_m: 100.0,
        kind: radalign::model::SensorKind::Mssr,
        sigma_range_m: 50.0,
        sigma_azimuth_deg: 0.07,
        scan_period_s: 4.0,
        max_range_m: Some(400_000.0),
        dimension: 2,
        time_reference: false,
    }
}

/// A plot of `sensor` at `time_ns`.
pub fn plot(sensor: Option<&str>, time_ns: i64, range_m: f64, azimuth_deg: f64) -> PlotMsg {
    PlotMsg {
        sensor: sensor.map(str::to_string),
        time_ns,
        range_m,
        azimuth_deg,
        height_m: Some(9_000.0),
        elevation_deg: None,
        mode3a: Some("1234".into()),
        mode_s: Some("3C6A1F".into()),
    }
}
