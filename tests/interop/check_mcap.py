"""Reads a Slurry recording with the Python MCAP tools a user would use, and checks it.

    python3 tests/interop/check_mcap.py RUN.mcap [--expect-status completed]

Checks, for every message of the file: the Python `mcap` reader reads it; JSON messages
validate against their channel's JSON Schema (`jsonschema`); protobuf messages decode with
`mcap-protobuf-support`; log time = publish time = the message's own timestamp, non-decreasing
per channel; per-channel counts match the summary statistics; the `scenario` and `result`
metadata and the `scenario.json` attachment are present. Exits non-zero on the first failure.
"""

import argparse
import json
import sys

import jsonschema
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

EXPECTED_TOPICS = {
    "/particles": ("json", "slurry.Particles"),
    "/solver/stats": ("json", "slurry.SolverStats"),
    "/scene/particles": ("protobuf", "foxglove.SceneUpdate"),
    "/scene/domain": ("protobuf", "foxglove.SceneUpdate"),
    "/fluid/grid": ("protobuf", "foxglove.Grid"),
    "/log": ("protobuf", "foxglove.Log"),
}


def field_of(schema, path):
    """The subschema a viewer message path (`particles[:].velocity`) reaches, or None."""
    for seg in path.split("."):
        name = seg[:-3] if seg.endswith("[:]") else seg
        schema = schema.get("properties", {}).get(name)
        if schema is None:
            return None
        if seg.endswith("[:]"):
            if schema.get("type") != "array":
                return None
            schema = schema["items"]
    return schema


def check_units(units, json_schemas, grid_fields):
    """Every key of the `units` metadata names a field of a recorded channel: a path into its
    JSON schema, or a field of the grid; and the clock is explained."""
    if "time" not in units:
        fail("units: no entry for the time")
    for key, unit in units.items():
        if key == "time":
            continue
        topic, _, path = key.partition(".")
        if not unit:
            fail(f"units: {key} has an empty unit")
        if topic == "/fluid/grid":
            if path not in grid_fields:
                fail(f"units: {key}: the grid has no field {path} ({sorted(grid_fields)})")
        elif topic in json_schemas:
            if field_of(json_schemas[topic], path) is None:
                fail(f"units: {key} is no field of {topic}'s schema")
        else:
            fail(f"units: {key}: no channel {topic} is recorded")


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def viewer_subset(topic, schema):
    """The JSON-schema subset the viewers' readers take: no $ref, one type name each."""
    def walk(node, path):
        if isinstance(node, dict):
            if "$ref" in node:
                fail(f"{topic}: schema uses $ref at {path}")
            t = node.get("type")
            if t is not None and not isinstance(t, str):
                fail(f"{topic}: schema type {t} at {path} is not a single name")
            for k, v in node.items():
                walk(v, f"{path}/{k}")
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, f"{path}/{i}")
    walk(schema, "")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("path")
    ap.add_argument("--expect-status", default="completed")
    ap.add_argument("--topics", default=",".join(EXPECTED_TOPICS),
                    help="comma-separated topics that must be present")
    args = ap.parse_args()

    with open(args.path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            fail("no summary section with statistics")
        if not summary.chunk_indexes:
            fail("no chunk indexes")
        topics = {c.topic: c for c in summary.channels.values()}
        for t in args.topics.split(","):
            if t not in topics:
                fail(f"channel {t} missing (have {sorted(topics)})")
            if t not in EXPECTED_TOPICS:
                fail(f"unknown channel {t} asked for")
            enc, schema_name = EXPECTED_TOPICS[t]
            ch = topics[t]
            schema = summary.schemas[ch.schema_id]
            if ch.message_encoding != enc or schema.name != schema_name:
                fail(f"{t}: {ch.message_encoding}/{schema.name}, expected {enc}/{schema_name}")

        validators = {}
        json_schemas = {}
        for ch in summary.channels.values():
            if ch.message_encoding == "json":
                schema = json.loads(summary.schemas[ch.schema_id].data)
                json_schemas[ch.topic] = schema
                jsonschema.Draft202012Validator.check_schema(schema)
                viewer_subset(ch.topic, schema)
                validators[ch.id] = jsonschema.Draft202012Validator(schema)

        factory = DecoderFactory()
        decoders = {}
        counts = {}
        last = {}
        n_json = n_proto = 0
        grid_fields = set()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            t = channel.topic
            if message.log_time != message.publish_time:
                fail(f"{t}: log time {message.log_time} != publish time {message.publish_time}")
            if message.log_time < last.get(t, 0):
                fail(f"{t}: log time went back to {message.log_time}")
            last[t] = message.log_time
            counts[channel.id] = counts.get(channel.id, 0) + 1
            if channel.message_encoding == "json":
                doc = json.loads(message.data)
                errors = sorted(validators[channel.id].iter_errors(doc), key=str)
                if errors:
                    fail(f"{t}: message does not match {schema.name}: {errors[0].message}")
                ns = doc["timestamp"]["sec"] * 1_000_000_000 + doc["timestamp"]["nsec"]
                if ns != message.log_time:
                    fail(f"{t}: stamped {ns}, logged {message.log_time}")
                n_json += 1
                continue
            if channel.id not in decoders:
                decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                if decoders[channel.id] is None:
                    fail(f"{t}: no protobuf decoder for {schema.name}")
            decoded = decoders[channel.id](message.data)
            if t.startswith("/scene/"):
                for e in decoded.entities:
                    ns = e.timestamp.seconds * 1_000_000_000 + e.timestamp.nanos
                    if ns != message.log_time:
                        fail(f"{t}: entity {e.id} stamped {ns}, logged {message.log_time}")
            else:
                ns = decoded.timestamp.seconds * 1_000_000_000 + decoded.timestamp.nanos
                if ns != message.log_time:
                    fail(f"{t}: stamped {ns}, logged {message.log_time}")
            if t == "/fluid/grid":
                grid_fields.update(f.name for f in decoded.fields)
                if decoded.row_stride != decoded.column_count * decoded.cell_stride:
                    fail("/fluid/grid: row stride does not match columns x cell stride")
                if len(decoded.data) % decoded.row_stride:
                    fail("/fluid/grid: data is not a whole number of rows")
            n_proto += 1

        stats = summary.statistics
        for cid, n in stats.channel_message_counts.items():
            if counts.get(cid, 0) != n:
                fail(f"channel {cid}: read {counts.get(cid, 0)} messages, summary says {n}")
        if n_json + n_proto != stats.message_count:
            fail(f"read {n_json + n_proto} messages, summary says {stats.message_count}")

        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        for name in ("scenario", "units", "result"):
            if name not in meta:
                fail(f"metadata {name} missing")
        check_units(meta["units"], json_schemas, grid_fields)
        if meta["result"].get("status") != args.expect_status:
            fail(f"result status {meta['result'].get('status')}, expected {args.expect_status}")
        atts = {a.name: a for a in reader.iter_attachments()}
        if "scenario.json" not in atts:
            fail("attachment scenario.json missing")
        json.loads(atts["scenario.json"].data)

    print(f"ok: {args.path}: {n_json} json + {n_proto} protobuf messages on "
          f"{len(counts)} channels, status {meta['result']['status']}, "
          f"{meta['scenario'].get('nx')}x{meta['scenario'].get('ny')} cells")


if __name__ == "__main__":
    main()
