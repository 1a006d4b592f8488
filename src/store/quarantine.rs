//! What the store quarantined, summed for a reader in a hurry: per input
//! file, kind and reason the items and plots. Reads the quarantine parts
//! the manifest lists (their `file`, `kind`, `reason` and `plots` columns,
//! never the raw bytes); writes nothing.

use std::collections::BTreeMap;
use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::UInt32Type;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;

use super::layout;
use super::reader::StoreReader;
use super::StoreError;

/// Quarantined items of one file with one reason.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct QuarantineCount {
    /// The input's file name (not its path).
    pub file: String,
    /// `chunk`, `record`, `message` or `plot`.
    pub kind: String,
    /// The reason without its per-item prefix (`plot 3: `).
    pub reason: String,
    pub items: u64,
    pub plots: u64,
}

/// The reason a batch's items share: `plot <n>: ` names the item, not the
/// fault.
fn reason_class(reason: &str) -> &str {
    if let Some(rest) = reason.strip_prefix("plot ") {
        if let Some((n, tail)) = rest.split_once(": ") {
            if !n.is_empty() && n.bytes().all(|c| c.is_ascii_digit()) {
                return tail;
            }
        }
    }
    reason
}

/// Every quarantined item summed by (file name, kind, reason), most items
/// first, then by file, kind and reason.
pub(crate) fn quarantine_counts(store: &StoreReader) -> Result<Vec<QuarantineCount>, StoreError> {
    let mut sums: BTreeMap<(String, String, String), (u64, u64)> = BTreeMap::new();
    for q in &store.manifest().quarantine {
        let path = layout::resolve(store.dir(), &q.path);
        let f = std::fs::File::open(&path).map_err(|e| StoreError::io(&path, e))?;
        let b = ParquetRecordBatchReaderBuilder::try_new(f)
            .map_err(|e| StoreError::parquet(&path, e))?;
        let schema = b.schema().clone();
        let idx = |n: &str| {
            schema
                .index_of(n)
                .map_err(|_| StoreError::format(&path, format!("column {n} missing")))
        };
        let cols = [idx("file")?, idx("kind")?, idx("reason")?, idx("plots")?];
        let mask = ProjectionMask::roots(b.parquet_schema(), cols);
        let reader = b
            .with_projection(mask)
            .build()
            .map_err(|e| StoreError::parquet(&path, e))?;
        for batch in reader {
            let batch = batch.map_err(|source| StoreError::Arrow {
                path: path.clone(),
                source,
            })?;
            let col = |n: &str| batch.column(batch.schema().index_of(n).expect("projected"));
            let (file, kind, reason) = (
                col("file").as_string::<i32>(),
                col("kind").as_string::<i32>(),
                col("reason").as_string::<i32>(),
            );
            let plots = col("plots").as_primitive::<UInt32Type>();
            for i in 0..batch.num_rows() {
                let name = crate::util::file_name_of(Path::new(file.value(i)));
                let key = (
                    name,
                    kind.value(i).to_string(),
                    reason_class(reason.value(i)).to_string(),
                );
                let e = sums.entry(key).or_default();
                e.0 += 1;
                e.1 += u64::from(plots.value(i));
            }
        }
    }
    let mut out: Vec<QuarantineCount> = sums
        .into_iter()
        .map(|((file, kind, reason), (items, plots))| QuarantineCount {
            file,
            kind,
            reason,
            items,
            plots,
        })
        .collect();
    out.sort_by(|a, b| {
        b.items
            .cmp(&a.items)
            .then_with(|| (&a.file, &a.kind, &a.reason).cmp(&(&b.file, &b.kind, &b.reason)))
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_item_prefix_is_not_the_reason() {
        assert_eq!(reason_class("plot 12: range_m is -5"), "range_m is -5");
        assert_eq!(reason_class("plot x: y"), "plot x: y");
        assert_eq!(reason_class("corrupt chunk: crc"), "corrupt chunk: crc");
    }
}
