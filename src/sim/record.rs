//! The simulator's MCAP output: channels and schemas per CONTRACT.md
//! section 1, a bounded reorder buffer that releases messages in reception
//! order, and writer options pinned so the bytes do not depend on the
//! machine. Must not generate plots.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};

use super::radar::OutMsg;
use crate::model::schema_name;

pub(super) const SENSOR_SCHEMA: &str = include_str!("../../schemas/sensor.schema.json");
pub(super) const PLOT_SCHEMA: &str = include_str!("../../schemas/plot.schema.json");
pub(super) const PLOT_BATCH_SCHEMA: &str = include_str!("../../schemas/plot_batch.schema.json");

pub(super) struct Recorder<W: Write + Seek> {
    w: mcap::Writer<W>,
    sensor_channel: u16,
    plot_channels: Vec<u16>,
    sequences: BTreeMap<u16, u32>,
    /// Keyed by (reception ns, sensor, per-sensor sequence): a total order
    /// that does not depend on how the messages were produced.
    buffer: BTreeMap<(i64, u16, u64), (i64, Vec<u8>)>,
    pub messages: u64,
    pub max_buffered: usize,
}

impl<W: Write + Seek> Recorder<W> {
    /// `sensors`: (id, batch mode) in sensor index order.
    pub(super) fn new(
        out: W,
        sensors: &[(String, bool)],
        zstd_level: u32,
        chunk_size: u64,
    ) -> mcap::McapResult<Self> {
        let opts = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_level(zstd_level.max(1))
            // Multithreaded zstd and the default (physical CPU count) would
            // make the bytes depend on the machine.
            .compression_threads(0)
            .chunk_size(Some(chunk_size))
            .library("radalign-sim/1")
            .profile("");
        let mut w = opts.create(out)?;
        let meta = BTreeMap::new();
        let sensor_schema =
            w.add_schema(schema_name::SENSOR, "jsonschema", SENSOR_SCHEMA.as_bytes())?;
        let plot_schema = w.add_schema(schema_name::PLOT, "jsonschema", PLOT_SCHEMA.as_bytes())?;
        let batch_schema = w.add_schema(
            schema_name::PLOT_BATCH,
            "jsonschema",
            PLOT_BATCH_SCHEMA.as_bytes(),
        )?;
        let sensor_channel = w.add_channel(sensor_schema, "/sensors", "json", &meta)?;
        let mut plot_channels = Vec::with_capacity(sensors.len());
        for (id, batch) in sensors {
            let schema = if *batch { batch_schema } else { plot_schema };
            plot_channels.push(w.add_channel(
                schema,
                &format!("/radar/{id}/plots"),
                "json",
                &meta,
            )?);
        }
        Ok(Recorder {
            w,
            sensor_channel,
            plot_channels,
            sequences: BTreeMap::new(),
            buffer: BTreeMap::new(),
            messages: 0,
            max_buffered: 0,
        })
    }

    fn write(
        &mut self,
        channel: u16,
        log_ns: i64,
        pub_ns: i64,
        data: &[u8],
    ) -> mcap::McapResult<()> {
        let seq = self.sequences.entry(channel).or_insert(0);
        let header = MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time: log_ns.max(0) as u64,
            publish_time: pub_ns.max(0) as u64,
        };
        *seq = seq.wrapping_add(1);
        self.messages += 1;
        self.w.write_to_known_channel(&header, data)
    }

    /// A `radalign.Sensor` message, written at once.
    pub(super) fn write_sensor(&mut self, time_ns: i64, data: &[u8]) -> mcap::McapResult<()> {
        self.write(self.sensor_channel, time_ns, time_ns, data)
    }

    pub(super) fn queue(&mut self, msgs: Vec<OutMsg>) {
        for m in msgs {
            self.buffer
                .insert((m.rec_ns, m.sensor, m.seq), (m.log_ns, m.data));
        }
        self.max_buffered = self.max_buffered.max(self.buffer.len());
    }

    /// Writes every queued message received before `bound_ns`.
    pub(super) fn release_before(&mut self, bound_ns: i64) -> mcap::McapResult<()> {
        while let Some(entry) = self.buffer.first_entry() {
            let (rec_ns, sensor, _) = *entry.key();
            if rec_ns >= bound_ns {
                break;
            }
            let (log_ns, data) = entry.remove();
            let ch = self.plot_channels[sensor as usize];
            self.write(ch, log_ns, rec_ns, &data)?;
        }
        Ok(())
    }

    pub(super) fn finish(mut self) -> mcap::McapResult<u64> {
        self.release_before(i64::MAX)?;
        self.w.finish()?;
        Ok(self.messages)
    }
}
