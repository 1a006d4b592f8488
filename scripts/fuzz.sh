#!/usr/bin/env bash
# Runs the cargo-fuzz targets under fuzz/ for SECONDS each (default 60):
# the MCAP reader, the JSON plot/batch/sensor decoding, the store's part
# reader, the bias prior and the ASTERIX decoder. Each starts from its
# committed corpus in fuzz/corpus/TARGET; new inputs go to a scratch copy
# and only those that add coverage are merged back. A finding is written
# to fuzz/artifacts/TARGET and fails the run; once fixed, move it to
# fuzz/regressions/TARGET/ under a name saying what it was
# (tests/fuzz_corpus.rs replays corpus and regressions on every test run).
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]
#
# Needs cargo-fuzz (`cargo install cargo-fuzz`). It wants nightly features:
# the nightly toolchain when installed, else RUSTC_BOOTSTRAP=1 on stable.
# ASan is on (zstd and lz4 are C), with debug assertions (overflow checks);
# FUZZ_SANITIZER=none builds faster. The
# first build compiles radalign and its dependencies instrumented (about
# 17 minutes on two cores); later ones only what changed.
set -euo pipefail
secs="${1:-60}"
shift || true
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root/fuzz"
if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz.sh: cargo-fuzz is not installed (cargo install cargo-fuzz)" >&2
    exit 2
fi
if rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
    fuzz=(cargo +nightly fuzz)
else
    export RUSTC_BOOTSTRAP=1
    fuzz=(cargo fuzz)
fi
san="${FUZZ_SANITIZER:-address}"
if [ $# -gt 0 ]; then targets=("$@"); else mapfile -t targets < <("${fuzz[@]}" list); fi
"${fuzz[@]}" build -O -a -s "$san"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t" "$scratch/$t"
    cp -r "corpus/$t/." "$scratch/$t/"
    echo "fuzz.sh: $t for ${secs} s"
    if ! "${fuzz[@]}" run -O -a -s "$san" "$t" "$scratch/$t" -- \
        -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 \
        -print_final_stats=1 2>"$scratch/$t.log"; then
        grep -E "ERROR|SUMMARY|Test unit written" "$scratch/$t.log" >&2 || tail -20 "$scratch/$t.log" >&2
        echo "fuzz.sh: $t: finding in fuzz/artifacts/$t" >&2
        exit 1
    fi
    grep -E "^stat::(number_of_executed_units|new_units_added)" "$scratch/$t.log" || true
    "${fuzz[@]}" run -O -a -s "$san" "$t" "corpus/$t" "$scratch/$t" -- -merge=1 >/dev/null 2>&1 || true
    echo "fuzz.sh: $t: no finding in ${secs} s; corpus: $(ls "corpus/$t" | wc -l) files"
done
