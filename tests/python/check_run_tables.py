#!/usr/bin/env python3
"""Opens a radalign run folder's replay tables as they are, with DuckDB
and/or pyarrow, and checks the types an analyst relies on
(docs/run-format.md, "Types of the three replay tables").

usage: check_run_tables.py RUN_DIR FIRST_TIME_NS

Exit 0 when every available engine agrees; 1 on a mismatch; 3 when neither
duckdb nor pyarrow can be imported (the caller decides whether that fails).
"""
import os
import sys

TABLES = ["tracks.parquet", "associations.parquet", "residuals.parquet"]


def check_duckdb(run, first_ns):
    import duckdb

    con = duckdb.connect()
    for t in TABLES:
        f = os.path.join(run, t)
        typ = con.execute(f"SELECT typeof(time_ns) FROM '{f}' LIMIT 1").fetchone()[0]
        if typ not in ("TIMESTAMPTZ_NS", "TIMESTAMP WITH TIME ZONE"):
            return f"duckdb: {t}.time_ns is {typ}, expected a UTC timestamp"
    f = os.path.join(run, "associations.parquet")
    got = con.execute(f"SELECT epoch_ns(min(time_ns)) FROM '{f}'").fetchone()[0]
    # Microsecond TIMESTAMPTZ in older DuckDB releases.
    if abs(got - first_ns) >= 1000:
        return f"duckdb: first time {got}, expected {first_ns}"
    tr = os.path.join(run, "tracks.parquet")
    nulls, sixk, rate_mismatch, bad3a, bads = con.execute(
        f"""SELECT count(*) FILTER (WHERE alt_m IS NULL),
                   count(*) FILTER (WHERE alt_m = 6000),
                   count(*) FILTER (WHERE (alt_m IS NULL) <> (alt_rate_mps IS NULL)),
                   count(*) FILTER (WHERE NOT regexp_full_match(mode3a, '[0-7]{{4}}')),
                   count(*) FILTER (WHERE NOT regexp_full_match(mode_s, '[0-9A-F]{{6}}'))
            FROM '{tr}'"""
    ).fetchone()
    if nulls == 0 or sixk or rate_mismatch:
        return f"duckdb: alt_m nulls {nulls}, = 6000: {sixk}, rate mismatch {rate_mismatch}"
    if bad3a or bads:
        return f"duckdb: {bad3a} mode3a, {bads} mode_s not in the contract's text form"
    codes = con.execute(
        f"SELECT DISTINCT mode3a, mode_s FROM '{tr}' WHERE mode_s IS NOT NULL"
    ).fetchall()
    if codes != [("1234", "3C4A5F")]:
        return f"duckdb: codes {codes}"
    # The tables join on their typed times.
    rs = os.path.join(run, "residuals.parquet")
    n, m = con.execute(
        f"SELECT (SELECT count(*) FROM '{rs}'), count(*) FROM '{rs}' r "
        f"JOIN '{f}' a USING (plot_id, time_ns)"
    ).fetchone()
    if n == 0 or n != m:
        return f"duckdb: {m} of {n} residuals join their association on (plot_id, time_ns)"
    print(f"duckdb {duckdb.__version__}: types ok, {nulls} track updates without height")
    return None


def check_pyarrow(run, first_ns):
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    for t in TABLES:
        tab = pq.read_table(os.path.join(run, t))
        typ = tab.schema.field("time_ns").type
        if typ != pa.timestamp("ns", tz="UTC"):
            return f"pyarrow: {t}.time_ns is {typ}"
    a = pq.read_table(os.path.join(run, "associations.parquet"))
    got = pc.min(a.column("time_ns").cast(pa.int64())).as_py()
    if got != first_ns:
        return f"pyarrow: first time {got}, expected {first_ns}"
    tr = pq.read_table(os.path.join(run, "tracks.parquet"))
    if tr.column("alt_m").null_count == 0:
        return "pyarrow: no null alt_m"
    for name in ("mode3a", "mode_s"):
        if not pa.types.is_string(tr.schema.field(name).type):
            return f"pyarrow: {name} is {tr.schema.field(name).type}"
    print(f"pyarrow {pa.__version__}: types ok")
    return None


def main():
    run, first_ns = sys.argv[1], int(sys.argv[2])
    engines = []
    for name, check in (("duckdb", check_duckdb), ("pyarrow", check_pyarrow)):
        try:
            __import__(name)
        except ImportError:
            continue
        engines.append(name)
        err = check(run, first_ns)
        if err:
            print(err, file=sys.stderr)
            return 1
    if not engines:
        print("neither duckdb nor pyarrow is installed", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
