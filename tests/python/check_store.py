#!/usr/bin/env python3
"""Opens a radalign plot store as it is, with DuckDB and/or pyarrow, and
checks row count and columns.

usage: check_store.py STORE_DIR EXPECTED_ROWS

Exit 0 when every available engine agrees; 1 on a mismatch; 3 when neither
duckdb nor pyarrow can be imported (the caller decides whether that fails).
"""
import json
import os
import sys

EXPECTED = {
    "time_ns", "range_m", "azimuth_deg", "height_m", "elevation_deg",
    "mode3a", "mode_s", "plot_id", "source_file", "message_index",
    "plot_index", "date", "sensor",
}


def check_duckdb(store, rows, sensors):
    import duckdb

    glob = os.path.join(store, "plots", "*", "*", "*.parquet")
    con = duckdb.connect()
    rel = con.sql(
        f"SELECT * FROM read_parquet('{glob}', hive_partitioning = true)"
    )
    cols = set(rel.columns)
    missing = EXPECTED - cols
    if missing:
        return f"duckdb: columns missing: {sorted(missing)}"
    n = con.execute(
        f"SELECT count(*) FROM read_parquet('{glob}', hive_partitioning = true)"
    ).fetchone()[0]
    if n != rows:
        return f"duckdb: {n} rows, expected {rows}"
    got = {
        r[0]
        for r in con.execute(
            f"SELECT DISTINCT CAST(sensor AS VARCHAR) FROM read_parquet('{glob}', hive_partitioning = true)"
        ).fetchall()
    }
    if not got <= sensors:
        return f"duckdb: sensors {sorted(got)} not all in sensors.json {sorted(sensors)}"
    bad = con.execute(
        f"SELECT count(*) FROM read_parquet('{glob}', hive_partitioning = true) "
        "WHERE range_m <= 0 OR azimuth_deg < 0 OR azimuth_deg >= 360"
    ).fetchone()[0]
    if bad:
        return f"duckdb: {bad} rows out of range"
    print(f"duckdb {duckdb.__version__}: {n} rows, columns ok")
    return None


def check_pyarrow(store, rows, sensors):
    import pyarrow.dataset as ds

    d = ds.dataset(os.path.join(store, "plots"), format="parquet", partitioning="hive")
    cols = set(d.schema.names)
    missing = EXPECTED - cols
    if missing:
        return f"pyarrow: columns missing: {sorted(missing)}"
    n = d.count_rows()
    if n != rows:
        return f"pyarrow: {n} rows, expected {rows}"
    print(f"pyarrow: {n} rows, columns ok")
    return None


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    store, rows = sys.argv[1], int(sys.argv[2])
    with open(os.path.join(store, "sensors.json")) as f:
        sensors = {s["id"] for s in json.load(f)}
    with open(os.path.join(store, "manifest.json")) as f:
        manifest = json.load(f)
    listed = sum(p["rows"] for p in manifest["parts"])
    if listed != rows:
        print(f"manifest lists {listed} rows, expected {rows}", file=sys.stderr)
        return 1
    engines = 0
    errors = []
    for check in (check_duckdb, check_pyarrow):
        try:
            err = check(store, rows, sensors)
        except ImportError:
            continue
        engines += 1
        if err:
            errors.append(err)
    if engines == 0:
        print("neither duckdb nor pyarrow is installed", file=sys.stderr)
        return 3
    for e in errors:
        print(e, file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
