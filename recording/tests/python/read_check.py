#!/usr/bin/env python3
"""Reads a recording with Python's `mcap` package the way a researcher would, checks
it against shared/FORMAT.md, and prints what it found as one JSON object.

Usage:
  read_check.py FILE            complete file: make_reader (uses the summary)
  read_check.py FILE --partial  file without footer (a crashed run's .active file):
                                NonSeekingReader(...).iter_messages(log_time_order=False),
                                counting messages until the reader stops at the cut

Output: {"topics": {topic: count}, "schemas": {topic: [name, encoding, message_encoding]},
         "properties": {topic: [the schema's property names, in order]},
         "metadata": {name: {key: value}}, "attachments": {name: [media_type, text]},
         "problems": [...], "error": null | "ExceptionType: message",
         "has_summary": bool}
Exit status 0 unless the file could not be read at all (complete mode) or a FORMAT.md
check failed (problems listed).
"""

import json
import sys

from mcap.reader import NonSeekingReader, make_reader

PER_TICK = {"/bench/sensors", "/bench/command", "/bench/controller", "/bench/setpoint"}
SCHEMAS = {
    "/bench/sensors": "deha.Sensors", "/bench/command": "deha.Command",
    "/bench/controller": "deha.Controller", "/bench/setpoint": "deha.Setpoint",
    "/bench/events": "deha.Event", "/bench/health": "deha.Health",
    "/bench/valve_edges": "deha.ValveEdge",
}


def ns_from_rfc3339(s):
    """RFC 3339 with up to 9 fraction digits and Z → Unix ns (datetime has µs only)."""
    from datetime import datetime, timezone
    s = s.replace("z", "Z")
    frac = 0
    if "." in s:
        head, rest = s.split(".", 1)
        digits = "".join(ch for ch in rest if ch.isdigit())
        tail = rest[len(digits):]
        frac = int((digits + "000000000")[:9])
        s = head + tail
    dt = datetime.fromisoformat(s.replace("Z", "+00:00"))
    return int(dt.replace(tzinfo=dt.tzinfo or timezone.utc).timestamp()) * 1_000_000_000 + frac


def main():
    path = sys.argv[1]
    partial = "--partial" in sys.argv[2:]
    out = {"topics": {}, "schemas": {}, "properties": {}, "metadata": {}, "attachments": {}, "problems": [],
           "error": None, "has_summary": False}
    problems = out["problems"]

    if not partial:
        with open(path, "rb") as f:
            r = make_reader(f)
            summary = r.get_summary()
            out["has_summary"] = summary is not None and summary.statistics is not None
            for m in r.iter_metadata():
                out["metadata"][m.name] = dict(m.metadata)
            for a in r.iter_attachments():
                out["attachments"][a.name] = [a.media_type, a.data.decode("utf-8", "replace")]
        start = None
        run = out["metadata"].get("run")
        if run and "started_utc" in run:
            start = ns_from_rfc3339(run["started_utc"])

    f = open(path, "rb")
    if partial:
        it = NonSeekingReader(f).iter_messages(log_time_order=False)
        start = None
    else:
        it = make_reader(f).iter_messages()
    try:
        for schema, channel, message in it:
            topic = channel.topic
            out["topics"][topic] = out["topics"].get(topic, 0) + 1
            if topic not in out["schemas"]:
                out["schemas"][topic] = [schema.name if schema else "", schema.encoding if schema else "",
                                         channel.message_encoding]
                if schema is not None:
                    doc = json.loads(schema.data)
                    if not isinstance(doc, dict):
                        problems.append(f"{topic}: schema is not a JSON object")
                    else:
                        out["properties"][topic] = list(doc.get("properties", {}).keys())
                if topic in SCHEMAS and (schema is None or schema.name != SCHEMAS[topic]):
                    problems.append(f"{topic}: schema name {schema.name if schema else None}")
            msg = json.loads(message.data)
            if message.log_time != message.publish_time:
                problems.append(f"{topic}: log_time != publish_time")
            if topic in PER_TICK and message.sequence != msg["seq"] % 2**32:
                problems.append(f"{topic}: sequence {message.sequence} != seq {msg['seq']}")
            if start is not None and "t" in msg and message.log_time - start != round(msg["t"] * 1e9):
                problems.append(f"{topic}: log_time != start + t ({message.log_time - start} vs {msg['t']})")
            if len(problems) > 20:
                break
    except Exception as e:  # a file cut short ends with an exception, by design
        out["error"] = f"{type(e).__name__}: {e}"
    f.close()
    json.dump(out, sys.stdout)
    print()
    if problems or (not partial and out["error"]):
        sys.exit(1)


if __name__ == "__main__":
    main()
