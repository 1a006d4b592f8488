//! The MCAP export for Foxglove's Map panel: Foxglove's well-known schemas
//! as JSON-schema channels (schema encoding `jsonschema`, message encoding
//! `json`). `/tracks` carries a `foxglove.LocationFix` per confirmed track
//! update; `/sites`, `/coverage` and `/track_paths` each one
//! `foxglove.GeoJSON` FeatureCollection at the night's start, so the map
//! shows them for the whole playback. Writer options are pinned and no
//! wall clock enters the file: the same run gives the same bytes.

use std::collections::BTreeMap;
use std::io::{self, Seek, Write};
use std::path::Path;

use ::mcap::records::{MessageHeader, Metadata};
use ::mcap::{Compression, WriteOptions, Writer};
use serde::Serialize;

use super::geojson::{self, Feature};
use super::{Fix, Night, TrackPath};
use crate::report::ReportError;

pub const TRACKS_TOPIC: &str = "/tracks";
pub const SITES_TOPIC: &str = "/sites";
pub const COVERAGE_TOPIC: &str = "/coverage";
pub const PATHS_TOPIC: &str = "/track_paths";
pub const LOCATION_FIX_SCHEMA_NAME: &str = "foxglove.LocationFix";
pub const GEOJSON_SCHEMA_NAME: &str = "foxglove.GeoJSON";

/// Foxglove's `foxglove.LocationFix` JSON schema, the fields radalign
/// fills (the optional heading, velocity, color and metadata are left
/// out; Foxglove reads messages by schema name).
pub(super) const LOCATION_FIX_SCHEMA: &str = r#"{
  "title": "foxglove.LocationFix",
  "description": "A navigation satellite fix for any Global Navigation Satellite System",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object",
      "title": "time",
      "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}
      },
      "description": "Timestamp of the message"
    },
    "frame_id": {
      "type": "string",
      "description": "Frame for the sensor. Latitude and longitude readings are at the origin of the frame."
    },
    "latitude": {"type": "number", "description": "Latitude in degrees"},
    "longitude": {"type": "number", "description": "Longitude in degrees"},
    "altitude": {"type": "number", "description": "Altitude in meters"},
    "position_covariance": {
      "type": "array",
      "items": {"type": "number"},
      "minItems": 9,
      "maxItems": 9,
      "description": "Position covariance (m^2) defined relative to a tangential plane through the reported position. The components are East, North, and Up (ENU), in row-major order."
    },
    "position_covariance_type": {
      "title": "foxglove.PositionCovarianceType",
      "description": "If `position_covariance` is available, `position_covariance_type` must be set to indicate the type of covariance.",
      "oneOf": [
        {"title": "UNKNOWN", "const": 0, "description": "Unknown position covariance type"},
        {"title": "APPROXIMATED", "const": 1, "description": "Position covariance is approximated"},
        {"title": "DIAGONAL_KNOWN", "const": 2, "description": "Position covariance is per-axis, so put it along the diagonal"},
        {"title": "KNOWN", "const": 3, "description": "Position covariance of the fix is known"}
      ]
    }
  },
  "required": ["timestamp", "frame_id", "latitude", "longitude", "altitude",
               "position_covariance", "position_covariance_type"]
}
"#;

/// Foxglove's `foxglove.GeoJSON` JSON schema.
pub(super) const GEOJSON_SCHEMA: &str = r#"{
  "title": "foxglove.GeoJSON",
  "description": "GeoJSON data for annotating maps",
  "type": "object",
  "properties": {
    "geojson": {"type": "string", "description": "GeoJSON data encoded as a UTF-8 string"}
  },
  "required": ["geojson"]
}
"#;

/// `foxglove.PositionCovarianceType` KNOWN: the horizontal block is the
/// tracker's full covariance, correlation included.
const COVARIANCE_KNOWN: u8 = 3;

/// The vertical variance of every fix, m^2 ((10 km)^2): tracks.parquet has
/// no height variance, and a value this large says "unknown" to a reader
/// that weighs by it, without claiming a precision nobody estimated.
pub(super) const VERTICAL_VARIANCE_M2: f64 = 1e8;

/// Writes the night's MCAP to `out` atomically.
pub(super) fn write(night: &Night, paths: &[TrackPath], out: &Path) -> Result<(), ReportError> {
    crate::util::write_atomic_with(out, |w| write_mcap(night, paths, w))
        .map_err(|e| ReportError::io(out, e))
}

fn write_mcap<W: Write + Seek>(night: &Night, paths: &[TrackPath], w: W) -> io::Result<()> {
    let mut out = McapOut::create(w).map_err(io::Error::other)?;
    out.write_metadata(night).map_err(io::Error::other)?;
    let t0 = log_time(night.start_ns)?;
    let layers: [(u16, Vec<Feature<'_>>); 3] = [
        (out.sites, geojson::site_features(&night.sites)),
        (out.coverage, geojson::coverage_features(&night.sites)),
        (out.paths, geojson::path_features(paths)),
    ];
    for (channel, features) in &layers {
        let msg = GeoJsonMsg {
            geojson: geojson::collection_text(features),
        };
        out.write(*channel, t0, &msg)?;
    }
    for f in &night.fixes {
        let t = log_time(f.time_ns)?;
        out.write(out.tracks, t, &location_fix(f))?;
    }
    out.w.finish().map_err(io::Error::other)?;
    Ok(())
}

/// MCAP log times are unsigned ns since the epoch.
fn log_time(time_ns: i64) -> io::Result<u64> {
    u64::try_from(time_ns).map_err(|_| {
        io::Error::other(format!(
            "time {time_ns} ns is before 1970 and cannot be an MCAP log time"
        ))
    })
}

/// The writer with its four channels and their message sequences.
struct McapOut<W: Write + Seek> {
    w: Writer<W>,
    tracks: u16,
    sites: u16,
    coverage: u16,
    paths: u16,
    sequences: BTreeMap<u16, u32>,
}

impl<W: Write + Seek> McapOut<W> {
    fn create(w: W) -> ::mcap::McapResult<Self> {
        let opts = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_level(3)
            // Multithreaded zstd (the default: one thread per physical
            // CPU) would make the bytes depend on the machine.
            .compression_threads(0)
            .library(concat!("radalign-export/", env!("CARGO_PKG_VERSION")))
            .profile("");
        let mut w = opts.create(w)?;
        let meta = BTreeMap::new();
        let fix_schema = w.add_schema(
            LOCATION_FIX_SCHEMA_NAME,
            "jsonschema",
            LOCATION_FIX_SCHEMA.as_bytes(),
        )?;
        let geo_schema =
            w.add_schema(GEOJSON_SCHEMA_NAME, "jsonschema", GEOJSON_SCHEMA.as_bytes())?;
        let sites = w.add_channel(geo_schema, SITES_TOPIC, "json", &meta)?;
        let coverage = w.add_channel(geo_schema, COVERAGE_TOPIC, "json", &meta)?;
        let paths = w.add_channel(geo_schema, PATHS_TOPIC, "json", &meta)?;
        let tracks = w.add_channel(fix_schema, TRACKS_TOPIC, "json", &meta)?;
        Ok(McapOut {
            w,
            tracks,
            sites,
            coverage,
            paths,
            sequences: BTreeMap::new(),
        })
    }

    /// Where the file came from, for whoever finds it on a share.
    fn write_metadata(&mut self, night: &Night) -> ::mcap::McapResult<()> {
        let mut metadata = BTreeMap::new();
        metadata.insert(
            "tool".to_string(),
            concat!("radalign ", env!("CARGO_PKG_VERSION")).to_string(),
        );
        if let Some(id) = &night.run_id {
            metadata.insert("run_id".to_string(), id.clone());
        }
        self.w.write_metadata(&Metadata {
            name: "radalign.export".to_string(),
            metadata,
        })
    }

    fn write<T: Serialize>(&mut self, channel: u16, log_time: u64, msg: &T) -> io::Result<()> {
        let data = serde_json::to_vec(msg)?;
        let seq = self.sequences.entry(channel).or_insert(0);
        let header = MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time,
            publish_time: log_time,
        };
        *seq = seq.wrapping_add(1);
        self.w
            .write_to_known_channel(&header, &data)
            .map_err(io::Error::other)
    }
}

#[derive(Serialize)]
struct GeoJsonMsg {
    geojson: String,
}

#[derive(Debug, Serialize)]
struct Time {
    sec: u64,
    nsec: u32,
}

#[derive(Debug, Serialize)]
struct LocationFixMsg {
    timestamp: Time,
    frame_id: String,
    latitude: f64,
    longitude: f64,
    altitude: f64,
    position_covariance: [f64; 9],
    position_covariance_type: u8,
}

/// A fix as a `foxglove.LocationFix`; `time_ns` must be >= 0 (checked by
/// `log_time` first). One frame per track, so a panel can tell tracks
/// apart on the one topic.
fn location_fix(f: &Fix) -> LocationFixMsg {
    let [ee, en, nn] = f.cov_enu;
    LocationFixMsg {
        timestamp: Time {
            sec: f.time_ns.div_euclid(1_000_000_000) as u64,
            nsec: f.time_ns.rem_euclid(1_000_000_000) as u32,
        },
        frame_id: format!("track {}", f.track_id),
        latitude: f.lat_deg,
        longitude: f.lon_deg,
        altitude: f.alt_m.unwrap_or(0.0),
        position_covariance: [ee, en, 0.0, en, nn, 0.0, 0.0, 0.0, VERTICAL_VARIANCE_M2],
        position_covariance_type: COVARIANCE_KNOWN,
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::fix;
    use super::*;

    fn validator(schema: &str) -> jsonschema::Validator {
        jsonschema::validator_for(&serde_json::from_str(schema).unwrap()).unwrap()
    }

    #[test]
    fn location_fix_maps_covariance_and_validates() {
        let mut f = fix(12, 1.5);
        f.cov_enu = [400.0, -25.0, 100.0];
        f.alt_m = Some(10_500.0);
        let v = serde_json::to_value(location_fix(&f)).unwrap();
        assert_eq!(v["frame_id"], "track 12");
        assert_eq!(
            v["timestamp"],
            serde_json::json!({"sec": 1, "nsec": 500_000_000})
        );
        assert_eq!(v["altitude"], 10_500.0);
        let c: Vec<f64> = serde_json::from_value(v["position_covariance"].clone()).unwrap();
        // Row-major ENU: the horizontal block with its correlation, no
        // horizontal-vertical terms, the vertical unknown.
        assert_eq!(c, [400.0, -25.0, 0.0, -25.0, 100.0, 0.0, 0.0, 0.0, 1e8]);
        assert_eq!(v["position_covariance_type"], 3);
        let val = validator(LOCATION_FIX_SCHEMA);
        assert!(val.is_valid(&v), "{v}");
        // The schema does check: a 4-element covariance or type 7 fails.
        let mut bad = v.clone();
        bad["position_covariance"] = serde_json::json!([1, 0, 0, 1]);
        assert!(!val.is_valid(&bad));
        bad = v.clone();
        bad["position_covariance_type"] = 7.into();
        assert!(!val.is_valid(&bad));
        // No height: altitude 0.
        let v = serde_json::to_value(location_fix(&fix(1, 0.0))).unwrap();
        assert_eq!(v["altitude"], 0.0);
    }

    #[test]
    fn geojson_message_validates() {
        let msg = serde_json::to_value(GeoJsonMsg {
            geojson: "{}".into(),
        })
        .unwrap();
        assert!(validator(GEOJSON_SCHEMA).is_valid(&msg));
        assert!(!validator(GEOJSON_SCHEMA).is_valid(&serde_json::json!({"geojson": 1})));
    }

    #[test]
    fn times_before_1970_are_an_error() {
        assert_eq!(log_time(5).unwrap(), 5);
        assert!(log_time(-1)
            .unwrap_err()
            .to_string()
            .contains("before 1970"));
    }
}
