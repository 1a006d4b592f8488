//! The partitioned Parquet plot store: layout, writer, reader.
