#!/usr/bin/env python3
"""Writes a recording that follows shared/FORMAT.md with Python's `mcap` package only.

It is the interoperability fixture generator: the Rust reader must read what another
program writes from the format description alone (recording/tests/recording_python.rs).
Values follow simple formulas so the Rust test can check them exactly:

  tick i (1 kHz):  seq = i, t = i / 1000
  /bench/sensors:  p_A = 1e5 + 0.5 i, p_B = 2e5 (absent when i % 100 == 7, a sensor
                   fault, with a `warning` event `sensor_fault`), x = 1e-4 i,
                   F_L = i - 250.0
  /bench/command:  V_PA = (i // 10) % 2, every other valve 0, mode "run"
  /bench/controller: x_ref = 1e-4 i, e = 0.0, u1 = 0.01, index = i % 43,
                   v_sel = 0.02, chamber_mode "F0", pumps "P1+P3"
  /bench/setpoint: x_ref = 1e-4 i (p_AC_set = 5e6 in the phase)
  /bench/health:   at i % 1000 == 999
  /bench/events:   run_start at 0, friction phase from t = 0.2 to 0.8 s
                   (data: experiment, direction "+", p_AC 5e6, p_BD 2.5e6), run_end last

Usage: write_fixture.py OUT.mcap [--seconds S] [--no-summary]
Prints a JSON summary (message count per topic) on stdout.
"""

import argparse
import json
import sys

from mcap.writer import CompressionType, IndexType, Writer

VALVES = ["V_PA", "V_RA", "V_PB", "V_RB", "V_PC", "V_RC", "V_PD", "V_RD", "1V1", "1V2", "1V3"]
START_NS = 1_709_287_200_250_000_000  # 2024-03-01T10:00:00.25Z


def schema(title, props, required):
    return json.dumps({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": {p: {"type": t} for p, t in props},
        "required": required,
    }).encode()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--no-summary", action="store_true")
    a = ap.parse_args()

    opts = {}
    if a.no_summary:
        opts = dict(index_types=IndexType.NONE, repeat_channels=False, repeat_schemas=False,
                    use_statistics=False, use_summary_offsets=False)
    counts = {}
    with open(a.out, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=64 * 1024, **opts)
        w.start(profile="", library="write_fixture.py")
        w.add_metadata("run", {
            "operator": "python fixture",
            "started_utc": "2024-03-01T10:00:00.250000Z",
            "host": "ci",
            "software": json.dumps({"name": "write_fixture.py", "version": "1", "git": ""}),
            "backend": "sim",
            "seed": "7",
            "experiment": "fixture",
            "rig": "ufsc-deha",
        })
        w.add_attachment(START_NS, START_NS, "rig.toml", "application/toml", b"[rig]\nname = \"ufsc-deha\"\n")
        w.add_attachment(START_NS, START_NS, "experiment.toml", "application/toml", b"[experiment]\nname = \"fixture\"\n")

        ch = {}
        defs = {
            "/bench/sensors": ("deha.Sensors", [("seq", "integer"), ("t", "number"), ("p_A", "number"),
                                                ("p_B", "number"), ("x", "number"), ("F_L", "number")], ["seq", "t"]),
            "/bench/command": ("deha.Command", [("seq", "integer"), ("t", "number")] + [(v, "integer") for v in VALVES]
                               + [("mode", "string")], ["seq", "t"] + VALVES + ["mode"]),
            "/bench/controller": ("deha.Controller", [("seq", "integer"), ("t", "number"), ("x_ref", "number"),
                                                      ("e", "number"), ("u1", "number"), ("index", "integer"),
                                                      ("v_sel", "number"), ("chamber_mode", "string"),
                                                      ("pumps", "string")],
                                  ["seq", "t", "x_ref", "e", "u1", "index", "v_sel", "chamber_mode", "pumps"]),
            "/bench/setpoint": ("deha.Setpoint", [("seq", "integer"), ("t", "number"), ("x_ref", "number"),
                                                  ("p_AC_set", "number")], ["seq", "t"]),
            "/bench/events": ("deha.Event", [("t", "number"), ("kind", "string"), ("name", "string"),
                                             ("data", "object")], ["t", "kind", "name", "data"]),
            "/bench/health": ("deha.Health", [("t", "number"), ("period_p50_us", "number"),
                                              ("period_p99_us", "number"), ("period_max_us", "number"),
                                              ("overruns", "integer"), ("dropped", "integer"),
                                              ("queue_depth", "integer")],
                              ["t", "period_p50_us", "period_p99_us", "period_max_us", "overruns", "dropped",
                               "queue_depth"]),
        }
        for topic, (name, props, req) in defs.items():
            sid = w.register_schema(name=name, encoding="jsonschema", data=schema(name, props, req))
            ch[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            counts[topic] = 0

        def put(topic, msg, seq=0):
            t_ns = START_NS + round(msg["t"] * 1e9)
            w.add_message(ch[topic], log_time=t_ns, publish_time=t_ns, sequence=seq % 2**32,
                          data=json.dumps(msg).encode())
            counts[topic] += 1

        n = int(round(a.seconds * 1000))
        for i in range(n):
            t = i / 1000
            if i == 0:
                put("/bench/events", {"t": t, "kind": "run_start", "name": "fixture", "data": {}})
            if i == 200:
                put("/bench/events", {"t": t, "kind": "phase_start", "name": "friction-0",
                                      "data": {"experiment": "friction", "direction": "+", "p_AC": 5e6,
                                               "p_BD": 2.5e6}})
            if i == 800:
                put("/bench/events", {"t": t, "kind": "phase_end", "name": "friction-0", "data": {}})
            s = {"seq": i, "t": t, "p_A": 1e5 + 0.5 * i, "p_B": 2e5, "x": 1e-4 * i, "F_L": i - 250.0}
            if i % 100 == 7:
                del s["p_B"]
                put("/bench/events", {"t": t, "kind": "warning", "name": "sensor_fault",
                                      "data": {"channel": "p_B", "value": "NaN", "seq": i}})
            put("/bench/sensors", s, i)
            c = {"seq": i, "t": t}
            for k, v in enumerate(VALVES):
                c[v] = (i // 10) % 2 if k == 0 else 0
            c["mode"] = "run"
            put("/bench/command", c, i)
            put("/bench/controller", {"seq": i, "t": t, "x_ref": 1e-4 * i, "e": 0.0, "u1": 0.01, "index": i % 43,
                                      "v_sel": 0.02, "chamber_mode": "F0", "pumps": "P1+P3"}, i)
            sp = {"seq": i, "t": t, "x_ref": 1e-4 * i}
            if 200 <= i <= 800:
                sp["p_AC_set"] = 5e6
            put("/bench/setpoint", sp, i)
            if i % 1000 == 999:
                put("/bench/health", {"t": t, "period_p50_us": 1000.0, "period_p99_us": 1012.5,
                                      "period_max_us": 1090.0, "overruns": 0, "dropped": 0, "queue_depth": 3})
            if i == n - 1:
                put("/bench/events", {"t": t, "kind": "run_end", "name": "fixture", "data": {}})
        w.finish()
    json.dump({"topics": counts}, sys.stdout)
    print()


if __name__ == "__main__":
    main()
