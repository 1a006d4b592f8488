#!/usr/bin/env bash
# Throughput and memory benchmark on the GIADS preset: builds the release
# binary once, then simulates N hours of samples/scenarios/giads.json,
# ingests the recording and replays the store, each stage under
# /usr/bin/time -v, and prints plots/s (wall clock and per CPU-second) and
# peak RSS per stage.
#
#   scripts/bench_giads.sh [--hours N] [--out DIR] [--no-build] [--replay-args "..."]
#
# --hours 1 (default) is the throughput run, --hours 24 the memory run.
# --replay-args passes extra options to `radalign replay` (for instance
# --no-bias to time the tracker alone).
set -euo pipefail
hours=1
out=out/bench_giads
build=1
replay_args=""
while [ $# -gt 0 ]; do
    case "$1" in
        --hours) hours="$2"; shift 2 ;;
        --out) out="$2"; shift 2 ;;
        --no-build) build=0; shift ;;
        --replay-args) replay_args="$2"; shift 2 ;;
        *) echo "unknown argument $1" >&2; exit 2 ;;
    esac
done
cd "$(dirname "$0")/.."
secs=$(python3 -c "print(int(float('$hours') * 3600))")
if [ "$build" = 1 ]; then
    cargo build --release --bin radalign
fi
bin=target/release/radalign
rm -rf "$out"
mkdir -p "$out/sim"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load before: $(cut -d' ' -f1-3 /proc/loadavg)"

stage() {
    local name=$1
    shift
    /usr/bin/time -v -o "$out/$name.time" "$@" >"$out/$name.out" 2>"$out/$name.err"
}

stage simulate "$bin" simulate --scenario samples/scenarios/giads.json --out "$out/sim" --duration-s "$secs"
stage ingest "$bin" ingest --json --store "$out/store" "$out/sim/recording.mcap"
# The replay runs with bias control (the replay's default since it has a
# --no-bias switch; older binaries had none and replayed without it).
if "$bin" replay --help | grep -q -- '--no-bias'; then
    default_bias="bias control on"
else
    default_bias="bias control off"
fi
echo "replay options: ${replay_args:-(none)}; default: $default_bias"
# shellcheck disable=SC2086
stage replay "$bin" replay --store "$out/store" --out "$out/run" $replay_args

python3 - "$out" <<'PY'
import json, re, sys
out = sys.argv[1]
plots = json.load(open(f"{out}/ingest.out"))["counts"]["stored"]
def parse(name):
    t = open(f"{out}/{name}.time").read()
    def num(key):
        return float(re.search(re.escape(key) + r":\s*([0-9.]+)", t).group(1))
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\):\s*(\S+)", t).group(1)
    secs = 0.0
    for part in wall.split(":"):
        secs = secs * 60 + float(part)
    cpu = num("User time (seconds)") + num("System time (seconds)")
    rss = num("Maximum resident set size (kbytes)") / 1024
    return secs, cpu, rss
print(f"plots: {plots}")
print("| stage | wall s | CPU s | plots/s (wall) | plots per CPU-s | peak RSS MB |")
print("| --- | ---: | ---: | ---: | ---: | ---: |")
for name in ["simulate", "ingest", "replay"]:
    w, c, r = parse(name)
    print(f"| {name} | {w:.1f} | {c:.1f} | {plots / w:,.0f} | {plots / c:,.0f} | {r:.0f} |")
PY
echo "run folder: $(du -sh "$out/run" | cut -f1) (replay options: ${replay_args:-(none)})"
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
