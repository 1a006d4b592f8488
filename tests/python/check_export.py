"""Independent readers of `radalign export`'s files (tests/export_cli.rs).

    check_export.py NIGHT.mcap NIGHT.geojson CONFIRMED_UPDATES

The MCAP is read with the official `mcap` reader; every message is
validated with `jsonschema` against the schema its channel carries, and the
GeoJSON strings of the foxglove.GeoJSON topics and the GeoJSON file are
checked with the `geojson` package plus the RFC 7946 rules it leaves out
(closed, counter-clockwise exterior rings; [lon, lat] ranges). Exit 0 when
all holds, 1 on a finding, 3 when a package is missing.
"""

import json
import sys

try:
    import geojson
    import jsonschema
    from mcap.reader import make_reader
except ImportError as e:  # the test turns this into an install hint
    print(f"missing module: {e}", file=sys.stderr)
    sys.exit(3)

EXPECTED_TOPICS = {
    "/tracks": "foxglove.LocationFix",
    "/sites": "foxglove.GeoJSON",
    "/coverage": "foxglove.GeoJSON",
    "/track_paths": "foxglove.GeoJSON",
}


def fail(msg):
    print(msg, file=sys.stderr)
    sys.exit(1)


def signed_area2(ring):
    return sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:]))


def check_position(p, where):
    if len(p) != 2 or not (-180 <= p[0] <= 360 and -90 <= p[1] <= 90):
        fail(f"{where}: {p} is not [lon, lat]")


def check_collection(obj, where):
    """geojson's validity plus ring orientation; returns the features."""
    if obj.get("type") != "FeatureCollection":
        fail(f"{where}: not a FeatureCollection")
    parsed = geojson.loads(json.dumps(obj))
    if not parsed.is_valid:
        fail(f"{where}: invalid GeoJSON: {parsed.errors()}")
    for f in obj["features"]:
        g = f["geometry"]
        if g["type"] == "Point":
            check_position(g["coordinates"], where)
        elif g["type"] == "LineString":
            if len(g["coordinates"]) < 2:
                fail(f"{where}: LineString of one position")
            for p in g["coordinates"]:
                check_position(p, where)
        elif g["type"] == "Polygon":
            ring = g["coordinates"][0]
            if ring[0] != ring[-1] or len(ring) < 4:
                fail(f"{where}: ring not closed")
            if signed_area2(ring) <= 0:
                fail(f"{where}: exterior ring not counter-clockwise")
            for p in ring:
                check_position(p, where)
        else:
            fail(f"{where}: unexpected geometry {g['type']}")
    return obj["features"]


def check_mcap(path, expected_fixes):
    validators = {}
    counts = {}
    last_time = -1
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if message.log_time < last_time:
                fail(f"log time goes back at {channel.topic} {message.log_time}")
            last_time = message.log_time
            if EXPECTED_TOPICS.get(channel.topic) != schema.name:
                fail(f"{channel.topic}: schema {schema.name}")
            if schema.encoding != "jsonschema" or channel.message_encoding != "json":
                fail(f"{channel.topic}: encodings {schema.encoding}/{channel.message_encoding}")
            if channel.id not in validators:
                s = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(s)
                cls.check_schema(s)
                validators[channel.id] = cls(s)
            msg = json.loads(message.data)
            errors = [e.message for e in validators[channel.id].iter_errors(msg)]
            if errors:
                fail(f"{channel.topic}: {errors[:3]}")
            if schema.name == "foxglove.LocationFix":
                t = msg["timestamp"]
                if t["sec"] * 10**9 + t["nsec"] != message.log_time:
                    fail("LocationFix timestamp is not its log time")
            else:
                check_collection(json.loads(msg["geojson"]), channel.topic)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    if set(counts) != set(EXPECTED_TOPICS):
        fail(f"topics {sorted(counts)}")
    if counts["/tracks"] != expected_fixes:
        fail(f"{counts['/tracks']} LocationFix messages, expected {expected_fixes}")
    return counts


def check_geojson_file(path):
    with open(path, encoding="utf-8") as f:
        obj = json.load(f)
    layers = {}
    for feat in check_collection(obj, path):
        layer = feat["properties"]["layer"]
        layers[layer] = layers.get(layer, 0) + 1
    if set(layers) != {"site", "coverage", "track"}:
        fail(f"layers {layers}")
    return layers


def main():
    mcap_path, geojson_path, expected = sys.argv[1], sys.argv[2], int(sys.argv[3])
    counts = check_mcap(mcap_path, expected)
    layers = check_geojson_file(geojson_path)
    print(json.dumps({"mcap_messages": counts, "geojson_features": layers}, sort_keys=True))


if __name__ == "__main__":
    main()
