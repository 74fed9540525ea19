"""An independent viewer of the bench's live view (tests/live_view.rs).

Written from the published description of the Foxglove WebSocket protocol
(subprotocol "foxglove.websocket.v1"), not from the server's code:

- the client offers the subprotocol; the server must select it;
- the server's first message is a JSON text message {"op": "serverInfo", ...};
- {"op": "advertise", "channels": [{id, topic, encoding, schemaName, schema,
  schemaEncoding}]} announces channels (more may follow, and "unadvertise" removes);
- the client sends {"op": "subscribe", "subscriptions": [{"id", "channelId"}]};
- messages arrive as binary frames: opcode 0x01, uint32 subscription id, uint64
  receive time stamp (ns), then the payload in the channel's encoding; all integers
  little-endian.

Usage: live_client.py ws://HOST:PORT OUT.json [--seconds N]

Subscribes to every advertised channel except the full-rate twins (topics ending in
"/full_rate"), validates every payload against its channel's JSON Schema, and when
the server closes the connection (or after N seconds) writes what it saw to OUT.json:
per topic the message count, the `seq` values in arrival order, the time stamps'
order, the schema violations; and every event (kind, name, t).
"""

import asyncio
import json
import struct
import sys

import jsonschema
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

SUBPROTOCOL = "foxglove.websocket.v1"


async def watch(url, seconds):
    seen = {
        "subprotocol": None,
        "server_info": None,
        "advertised": [],
        "topics": {},
        "events": [],
        "statuses": [],
        "protocol_errors": [],
    }
    channels = {}  # channel id -> (topic, validator)
    subscriptions = {}  # subscription id -> channel id
    next_sub = 0
    async with connect(url, subprotocols=[SUBPROTOCOL], max_size=None, compression=None) as ws:
        seen["subprotocol"] = ws.subprotocol
        first = json.loads(await ws.recv())
        seen["server_info"] = first
        if first.get("op") != "serverInfo":
            seen["protocol_errors"].append(f"first message is not serverInfo: {first}")

        async def subscribe_new():
            nonlocal next_sub
            subs = []
            for cid, (topic, _) in channels.items():
                if topic.endswith("/full_rate") or cid in subscriptions.values():
                    continue
                subscriptions[next_sub] = cid
                subs.append({"id": next_sub, "channelId": cid})
                next_sub += 1
            if subs:
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

        loop = asyncio.get_running_loop()
        deadline = loop.time() + seconds
        while True:
            left = deadline - loop.time()
            if left <= 0:
                break
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=left)
            except (ConnectionClosed, asyncio.TimeoutError):
                break
            if isinstance(msg, str):
                m = json.loads(msg)
                op = m.get("op")
                if op == "advertise":
                    for c in m["channels"]:
                        if c.get("encoding") != "json" or c.get("schemaEncoding") != "jsonschema":
                            seen["protocol_errors"].append(f"channel {c.get('topic')}: not json/jsonschema")
                        schema = json.loads(c["schema"])
                        cls = jsonschema.validators.validator_for(schema)
                        cls.check_schema(schema)
                        channels[c["id"]] = (c["topic"], cls(schema))
                        seen["advertised"].append({"id": c["id"], "topic": c["topic"], "schemaName": c["schemaName"]})
                    await subscribe_new()
                elif op == "unadvertise":
                    for cid in m["channelIds"]:
                        channels.pop(cid, None)
                        for sid in [s for s, c in subscriptions.items() if c == cid]:
                            del subscriptions[sid]
                elif op == "status":
                    seen["statuses"].append(m)
                continue
            if len(msg) < 13 or msg[0] != 0x01:
                seen["protocol_errors"].append(f"binary frame of {len(msg)} bytes, opcode {msg[:1].hex()}")
                continue
            sub, stamp = struct.unpack_from("<IQ", msg, 1)
            cid = subscriptions.get(sub)
            if cid is None or cid not in channels:
                seen["protocol_errors"].append(f"message for unknown subscription {sub}")
                continue
            topic, validator = channels[cid]
            payload = json.loads(msg[13:])
            t = seen["topics"].setdefault(
                topic, {"count": 0, "seqs": [], "stamps_in_order": True, "last_stamp": 0, "invalid": 0, "errors": []}
            )
            t["count"] += 1
            if "seq" in payload:
                t["seqs"].append(payload["seq"])
            if stamp < t["last_stamp"]:
                t["stamps_in_order"] = False
            t["last_stamp"] = stamp
            errors = [e.message for e in validator.iter_errors(payload)]
            if errors:
                t["invalid"] += 1
                if len(t["errors"]) < 5:
                    t["errors"].append({"payload": payload, "errors": errors})
            if topic == "/bench/events":
                seen["events"].append({"kind": payload.get("kind"), "name": payload.get("name"), "t": payload.get("t")})
    return seen


def main():
    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    url, out = sys.argv[1], sys.argv[2]
    seconds = float(sys.argv[sys.argv.index("--seconds") + 1]) if "--seconds" in sys.argv else 120.0
    seen = asyncio.run(watch(url, seconds))
    with open(out, "w") as f:
        json.dump(seen, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
