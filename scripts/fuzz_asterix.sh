#!/usr/bin/env bash
# Runs the cargo-fuzz target of the ASTERIX decoder (fuzz/) for a bounded
# time, starting from (and adding to) the committed corpus.
#
#   scripts/fuzz_asterix.sh [SECONDS]      default 60
#
# Needs cargo-fuzz (`cargo install cargo-fuzz`). cargo-fuzz wants nightly
# features; RUSTC_BOOTSTRAP=1 lets the stable toolchain provide them. ASan is
# on by default, with debug assertions (overflow checks); FUZZ_SANITIZER=none
# builds faster (the decoder is safe Rust, bounds checks stay on).
# Exit status: 0 if no crash was found in the time given.
set -euo pipefail
secs="${1:-60}"
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root/fuzz"
if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz_asterix.sh: cargo-fuzz is not installed (cargo install cargo-fuzz)" >&2
    exit 2
fi
export RUSTC_BOOTSTRAP=1
# A scratch copy of the corpus takes the new inputs; merge them back small.
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
cp corpus/asterix_decode/* "$scratch/"
cargo fuzz run -s "${FUZZ_SANITIZER:-address}" -a asterix_decode "$scratch" -- \
    -max_total_time="$secs" -max_len=4096 -timeout=10 -rss_limit_mb=2048 -print_final_stats=1
# Keep the corpus minimal: merge only inputs that add coverage.
cargo fuzz run -s "${FUZZ_SANITIZER:-address}" -a asterix_decode corpus/asterix_decode "$scratch" -- \
    -merge=1 -max_len=4096 >/dev/null 2>&1 || true
echo "fuzz_asterix.sh: no crash in ${secs} s; corpus: $(ls corpus/asterix_decode | wc -l) files"
