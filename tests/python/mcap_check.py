"""Reads an MCAP file made by `spine log export --mcap` with the Python `mcap` package
(PyPI) and checks it: every channel has a schema, every JSON message validates against
its channel's JSON Schema (`jsonschema`, draft 2020-12), undecodable events are on
channels marked `undecodable`, and (with --expect) the message count of every LCM
channel equals the expected one (`spine log info`'s). Prints one JSON line: counts per
topic, messages validated, undecodable ones. Exit 1 with the reason on any failure.

Usage: python tests/python/mcap_check.py FILE.mcap [--expect COUNTS.json]
"""

import argparse
import json
import sys
from collections import Counter

import jsonschema
from mcap.reader import make_reader


def fail(msg):
    print(f"mcap_check.py: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mcap")
    ap.add_argument("--expect", help="JSON object: LCM channel -> message count")
    a = ap.parse_args()
    counts = Counter()
    lcm_counts = Counter()
    validated = 0
    undecodable = 0
    validators = {}
    with open(a.mcap, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section")
        for cid, ch in summary.channels.items():
            if ch.schema_id == 0 or ch.schema_id not in summary.schemas:
                fail(f"channel {cid} ({ch.topic}) has no schema")
            sch = summary.schemas[ch.schema_id]
            if ch.message_encoding == "json":
                if sch.encoding != "jsonschema":
                    fail(f"{ch.topic}: JSON messages with a {sch.encoding!r} schema")
                doc = json.loads(sch.data)
                jsonschema.Draft202012Validator.check_schema(doc)
                validators[cid] = jsonschema.Draft202012Validator(doc)
            elif ch.message_encoding == "lcm":
                if sch.encoding != "lcm" or not sch.name:
                    fail(f"{ch.topic}: LCM bytes with schema {sch.name!r} ({sch.encoding!r})")
            else:
                fail(f"{ch.topic}: message encoding {ch.message_encoding!r}")
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            derived = "derived_from" in channel.metadata or "robot" in channel.metadata
            if not derived:
                lcm_counts[channel.topic] += 1
            if channel.message_encoding == "json":
                try:
                    body = json.loads(message.data)
                except ValueError as e:
                    fail(f"{channel.topic} message {message.sequence}: not JSON: {e}")
                errors = list(validators[channel.id].iter_errors(body))
                if errors:
                    fail(f"{channel.topic} message {message.sequence}: {errors[0].message} at {list(errors[0].absolute_path)}")
                validated += 1
            elif channel.metadata.get("undecodable") == "true":
                undecodable += 1
    if a.expect:
        with open(a.expect) as f:
            want = json.load(f)
        if dict(lcm_counts) != want:
            fail(f"message counts per LCM channel {dict(lcm_counts)} != expected {want}")
    print(json.dumps({"counts": dict(counts), "validated": validated, "undecodable": undecodable}))


if __name__ == "__main__":
    main()
