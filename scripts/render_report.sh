#!/bin/sh
# Renders a report.html to a PNG with headless Chromium, for a visual check:
#   scripts/render_report.sh REPORT.html OUT.png [WIDTHxHEIGHT]
# Install Chromium with: apt-get update && apt-get install -y chromium
# The page is self-contained; networking features are switched off anyway.
set -eu
if [ $# -lt 2 ]; then
    echo "usage: $0 REPORT.html OUT.png [WIDTH,HEIGHT]" >&2
    exit 2
fi
html=$1
out=$2
size=${3:-1400,3000}
if [ ! -f "$html" ]; then
    echo "$0: $html: no such file" >&2
    exit 2
fi
browser=$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)
if [ -z "$browser" ]; then
    echo "$0: no chromium found; apt-get install -y chromium" >&2
    exit 2
fi
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT
abs_html=$(cd "$(dirname "$html")" && pwd)/$(basename "$html")
case $out in
    /*) abs_out=$out ;;
    *) abs_out=$(pwd)/$out ;;
esac
"$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --hide-scrollbars --user-data-dir="$profile" \
    --screenshot="$abs_out" --window-size="$size" "file://$abs_html" \
    >/dev/null 2>"$profile/chromium.log" || {
    cat "$profile/chromium.log" >&2
    exit 1
}
if [ ! -s "$abs_out" ]; then
    echo "$0: chromium wrote no screenshot" >&2
    cat "$profile/chromium.log" >&2
    exit 1
fi
echo "$abs_out"
