//! The store's JSON files and Parquet columns match schemas/store_*.json.

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int64Type, UInt16Type, UInt32Type, UInt64Type};
use arrow_array::{Array, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use radalign::ingest::{ingest, IngestOptions};
use radalign_testkit::{plot, sensor, Fixture, FixtureOptions};
use serde_json::{json, Value};
use std::path::Path;

const T0: i64 = 1_767_225_600_000_000_000;

fn schema(name: &str) -> Value {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("schemas")
        .join(name);
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

fn validate(schema: &Value, v: &Value, what: &str) {
    let val = jsonschema::validator_for(schema).unwrap();
    let errors: Vec<String> = val
        .iter_errors(v)
        .map(|e| format!("{e} at {}", e.instance_path))
        .collect();
    assert!(errors.is_empty(), "{what}: {errors:#?}");
}

fn store() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let mut f = Fixture::in_memory(FixtureOptions::default());
    let mut s = sensor("R1", 50.0, 8.0);
    s.name = Some("Alpha".into());
    f.sensor(&s, T0 as u64);
    f.sensor(&sensor("R2", 51.0, 8.0), T0 as u64);
    for i in 0..500i64 {
        let mut p = plot(
            Some(if i % 2 == 0 { "R1" } else { "R2" }),
            T0 + i * 1_000_000,
            100.0 + i as f64,
            1.0,
        );
        if i % 3 == 0 {
            p.height_m = None;
            p.mode_s = None;
            p.elevation_deg = Some(1.5);
        }
        f.plot(&p, T0 as u64);
    }
    f.raw_plot(b"{oops", T0 as u64);
    f.plot(&plot(Some("R1"), T0, -1.0, 1.0), T0 as u64);
    f.plot(&plot(Some("R5"), T0, 1.0, 1.0), T0 as u64);
    let input = dir.path().join("rec.mcap");
    std::fs::write(&input, f.into_bytes()).unwrap();
    let st = dir.path().join("store");
    ingest(&[input], &st, &IngestOptions::default()).unwrap();
    (dir, st)
}

#[test]
fn manifest_and_sensors_match_their_schemas() {
    let (_d, st) = store();
    let m: Value =
        serde_json::from_slice(&std::fs::read(st.join("manifest.json")).unwrap()).unwrap();
    let s: Value =
        serde_json::from_slice(&std::fs::read(st.join("sensors.json")).unwrap()).unwrap();
    validate(&schema("store_manifest.json"), &m, "manifest.json");
    validate(&schema("store_sensors.json"), &s, "sensors.json");
    assert_eq!(m["sensors"], s);
    assert_eq!(
        schema("store_manifest.json")["$defs"]["sensor"],
        schema("store_sensors.json")["$defs"]["sensor"],
        "the two copies of the sensor schema differ"
    );
    // The schemas reject what the store must never contain.
    let mut bad = m.clone();
    bad["parts"][0]["path"] = json!("plots/date=2026-01-01/sensor=../x/part-00000.parquet");
    assert!(!jsonschema::is_valid(&schema("store_manifest.json"), &bad));
    let mut bad = s.clone();
    bad[0]["id"] = json!("a/b");
    assert!(!jsonschema::is_valid(&schema("store_sensors.json"), &bad));
}

fn arrow_name(t: &DataType) -> &'static str {
    match t {
        DataType::Int64 => "Int64",
        DataType::UInt64 => "UInt64",
        DataType::UInt32 => "UInt32",
        DataType::UInt16 => "UInt16",
        DataType::Float64 => "Float64",
        DataType::Utf8 => "Utf8",
        DataType::Binary => "Binary",
        _ => "other",
    }
}

/// Columns, types and nullability of a Parquet file against a row schema;
/// then every row, as JSON, against the schema.
fn check_parquet(path: &Path, sch: &Value) {
    let f = std::fs::File::open(path).unwrap();
    let b = ParquetRecordBatchReaderBuilder::try_new(f).unwrap();
    let arrow = b.schema().clone();
    let props = sch["properties"].as_object().unwrap();
    let required: Vec<&str> = sch["required"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(arrow.fields().len(), props.len(), "{}", path.display());
    for field in arrow.fields() {
        let p = &props[field.name()];
        assert_eq!(
            p["x-parquet"],
            arrow_name(field.data_type()),
            "column {}",
            field.name()
        );
        assert_eq!(
            field.is_nullable(),
            !required.contains(&field.name().as_str()),
            "nullability of {}",
            field.name()
        );
    }
    let val = jsonschema::validator_for(sch).unwrap();
    for batch in b.build().unwrap() {
        let batch = batch.unwrap();
        for r in 0..batch.num_rows() {
            let v = row_json(&batch, r);
            let errs: Vec<String> = val.iter_errors(&v).map(|e| e.to_string()).collect();
            assert!(
                errs.is_empty(),
                "{}: row {r}: {errs:?} in {v}",
                path.display()
            );
        }
    }
}

fn row_json(b: &RecordBatch, r: usize) -> Value {
    let mut o = serde_json::Map::new();
    for (i, f) in b.schema().fields().iter().enumerate() {
        let c = b.column(i);
        let v = if c.is_null(r) {
            Value::Null
        } else {
            match f.data_type() {
                DataType::Int64 => json!(c.as_primitive::<Int64Type>().value(r)),
                DataType::UInt64 => json!(c.as_primitive::<UInt64Type>().value(r)),
                DataType::UInt32 => json!(c.as_primitive::<UInt32Type>().value(r)),
                DataType::UInt16 => json!(c.as_primitive::<UInt16Type>().value(r)),
                DataType::Float64 => json!(c.as_primitive::<Float64Type>().value(r)),
                DataType::Utf8 => json!(c.as_string::<i32>().value(r)),
                DataType::Binary => json!(format!("{} bytes", c.as_binary::<i32>().value(r).len())),
                t => panic!("unexpected type {t}"),
            }
        };
        o.insert(f.name().clone(), v);
    }
    Value::Object(o)
}

#[test]
fn parquet_columns_match_their_schemas() {
    let (_d, st) = store();
    let r = radalign::store::StoreReader::open(&st).unwrap();
    let m = r.manifest();
    assert_eq!(m.parts.len(), 2);
    for p in &m.parts {
        check_parquet(&st.join(&p.path), &schema("store_plots.json"));
    }
    assert_eq!(m.quarantine.len(), 1);
    assert_eq!(m.quarantine[0].rows, 3);
    check_parquet(
        &st.join(&m.quarantine[0].path),
        &schema("store_quarantine.json"),
    );
}
