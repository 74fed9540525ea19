#!/usr/bin/env node
// Reads a recording with Foxglove's TypeScript MCAP reader (@mcap/core, zstd chunks
// through fzstd), the way a web tool would, checks it against docs/recording-format.md
// and prints what it found as one JSON object. The Node side of
// recording/tests/recording_node.rs (install: npm ci --prefix recording/tests/node).
//
// Usage:
//   node read_check.mjs FILE            complete file: McapIndexedReader (summary,
//                                       chunk and message indexes); a file with a
//                                       footer but no summary is read with the stream
//                                       reader instead (has_summary: false)
//   node read_check.mjs FILE --partial  file without footer (a crashed run's .active
//                                       file): McapStreamReader over the whole file,
//                                       counting messages until it stops at the cut
//
// Output: {"reader": "indexed" | "stream", "has_summary": bool, "library": str,
//          "topics": {topic: count},
//          "schemas": {topic: {"name", "encoding", "message_encoding",
//                              "properties": [keys of the JSON Schema's properties, in order],
//                              "required": [...]}},
//          "metadata": {name: {key: value}}, "attachments": {name: media_type},
//          "problems": [...], "error": null | "Error: message"}
// "schemas" lists every channel the reader saw (with or without messages), "topics"
// the topics that have messages. Problems: a schema that is not a JSON object, a wrong
// schema name, a message that is not JSON or not an object, a missing required field, a
// value of the wrong type or outside its enum/minimum, log_time != publish_time,
// log_time != run start + t, a per-tick `seq` != the MCAP sequence, statistics that
// disagree with the messages read.
// Exit status 0 unless the file could not be read (complete mode: any error; partial
// mode: not even the header) or a problem was found.

import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { decompress as zstdDecompress } from "fzstd";
import { open, readFile } from "node:fs/promises";

const PER_TICK = new Set(["/bench/sensors", "/bench/command", "/bench/controller", "/bench/setpoint"]);
const SCHEMAS = {
  "/bench/sensors": "deha.Sensors",
  "/bench/command": "deha.Command",
  "/bench/controller": "deha.Controller",
  "/bench/setpoint": "deha.Setpoint",
  "/bench/events": "deha.Event",
  "/bench/health": "deha.Health",
  "/bench/valve_edges": "deha.ValveEdge",
};
const MAX_PROBLEMS = 50;

const decompressHandlers = {
  zstd: (buffer, decompressedSize) => {
    const out = zstdDecompress(buffer, new Uint8Array(Number(decompressedSize)));
    if (BigInt(out.byteLength) !== decompressedSize) {
      throw new Error(`zstd chunk decompressed to ${out.byteLength} bytes, chunk record says ${decompressedSize}`);
    }
    return out;
  },
};

/** RFC 3339 with up to 9 fraction digits → Unix ns (BigInt); Date has ms only. */
function nsFromRfc3339(s) {
  const m = /^(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2})(?:\.(\d{1,9}))?(Z|[+-]\d{2}:\d{2})$/i.exec(s);
  if (!m) {
    return undefined;
  }
  const zone = m[3].toUpperCase() === "Z" ? "Z" : m[3];
  const ms = Date.parse(`${m[1]}${zone}`);
  if (Number.isNaN(ms)) {
    return undefined;
  }
  return BigInt(ms) * 1_000_000n + BigInt((m[2] ?? "").padEnd(9, "0"));
}

/** The file as an IReadable for McapIndexedReader. */
async function fileReadable(path) {
  const handle = await open(path, "r");
  const { size } = await handle.stat();
  return {
    handle,
    readable: {
      size: async () => BigInt(size),
      read: async (offset, length) => {
        const buf = new Uint8Array(Number(length));
        const { bytesRead } = await handle.read(buf, 0, buf.byteLength, Number(offset));
        if (bytesRead !== buf.byteLength) {
          throw new Error(`short read at ${offset}: ${bytesRead} of ${length} bytes`);
        }
        return buf;
      },
    },
  };
}

function typeOk(type, v) {
  switch (type) {
    case "number":
      return typeof v === "number" && Number.isFinite(v);
    case "integer":
      return Number.isInteger(v);
    case "string":
      return typeof v === "string";
    case "object":
      return v !== null && typeof v === "object" && !Array.isArray(v);
    default:
      return true;
  }
}

function main() {
  const args = process.argv.slice(2);
  const path = args.find((a) => !a.startsWith("--"));
  const partial = args.includes("--partial");
  if (!path) {
    process.stderr.write("usage: node read_check.mjs FILE [--partial]\n");
    process.exit(2);
  }
  const out = {
    reader: partial ? "stream" : "indexed",
    has_summary: false,
    library: null,
    topics: {},
    schemas: {},
    metadata: {},
    attachments: {},
    problems: [],
    error: null,
  };
  let moreProblems = 0;
  const problem = (p) => {
    if (out.problems.length < MAX_PROBLEMS) {
      out.problems.push(p);
    } else {
      moreProblems += 1;
    }
  };

  // Per channel: topic and the parsed schema, once.
  const channels = new Map();
  const schemaById = new Map();
  const addSchema = (s) => schemaById.set(s.id, s);
  const addChannel = (ch) => {
    if (channels.has(ch.id)) {
      return;
    }
    const schema = schemaById.get(ch.schemaId);
    const info = {
      name: schema ? schema.name : "",
      encoding: schema ? schema.encoding : "",
      message_encoding: ch.messageEncoding,
      properties: [],
      required: [],
    };
    let doc;
    if (schema) {
      try {
        doc = JSON.parse(new TextDecoder("utf-8", { fatal: true }).decode(schema.data));
      } catch (e) {
        problem(`${ch.topic}: schema is not JSON (${e.message})`);
      }
      if (doc !== undefined && !typeOk("object", doc)) {
        problem(`${ch.topic}: schema is not a JSON object`);
        doc = undefined;
      }
    }
    const props = doc && typeOk("object", doc.properties) ? doc.properties : {};
    info.properties = Object.keys(props);
    info.required = doc && Array.isArray(doc.required) ? doc.required : [];
    if (ch.topic in SCHEMAS && info.name !== SCHEMAS[ch.topic]) {
      problem(`${ch.topic}: schema name ${JSON.stringify(info.name)}, expected ${SCHEMAS[ch.topic]}`);
    }
    if (schema && schema.encoding !== "jsonschema") {
      problem(`${ch.topic}: schema encoding ${JSON.stringify(schema.encoding)}`);
    }
    if (ch.messageEncoding !== "json") {
      problem(`${ch.topic}: message encoding ${JSON.stringify(ch.messageEncoding)}`);
    }
    out.schemas[ch.topic] = info;
    channels.set(ch.id, { topic: ch.topic, props, required: info.required, index: 0 });
  };

  let start; // run start, Unix ns, from the `run` metadata (complete mode)
  const decoder = new TextDecoder("utf-8", { fatal: true });
  const onMessage = (m) => {
    const ch = channels.get(m.channelId);
    if (!ch) {
      problem(`message on unknown channel ${m.channelId}`);
      return;
    }
    const { topic } = ch;
    const i = ch.index++;
    out.topics[topic] = (out.topics[topic] ?? 0) + 1;
    let msg;
    try {
      msg = JSON.parse(decoder.decode(m.data));
    } catch (e) {
      problem(`${topic}[${i}]: not JSON (${e.message})`);
      return;
    }
    if (!typeOk("object", msg)) {
      problem(`${topic}[${i}]: not a JSON object`);
      return;
    }
    for (const r of ch.required) {
      if (!(r in msg)) {
        problem(`${topic}[${i}]: required field ${r} missing`);
      }
    }
    for (const [k, v] of Object.entries(msg)) {
      const p = ch.props[k];
      if (!p) {
        continue;
      }
      if (p.type && !typeOk(p.type, v)) {
        problem(`${topic}[${i}]: ${k} = ${JSON.stringify(v)} is not of type ${p.type}`);
      } else if (Array.isArray(p.enum) && !p.enum.includes(v)) {
        problem(`${topic}[${i}]: ${k} = ${JSON.stringify(v)} is not one of ${JSON.stringify(p.enum)}`);
      } else if (typeof p.minimum === "number" && v < p.minimum) {
        problem(`${topic}[${i}]: ${k} = ${v} is below its minimum ${p.minimum}`);
      }
    }
    if (m.logTime !== m.publishTime) {
      problem(`${topic}[${i}]: log_time ${m.logTime} != publish_time ${m.publishTime}`);
    }
    if (PER_TICK.has(topic) && Number.isInteger(msg.seq) && m.sequence !== msg.seq % 2 ** 32) {
      problem(`${topic}[${i}]: sequence ${m.sequence} != seq ${msg.seq}`);
    }
    if (start !== undefined && typeof msg.t === "number") {
      const want = start + BigInt(Math.round(msg.t * 1e9));
      if (m.logTime !== want) {
        problem(`${topic}[${i}]: log_time ${m.logTime} != start + t (${want}, t = ${msg.t})`);
      }
    }
  };

  const onStreamRecord = (r) => {
    switch (r.type) {
      case "Header":
        out.library = r.library;
        break;
      case "Schema":
        addSchema(r);
        break;
      case "Channel":
        addChannel(r);
        break;
      case "Message":
        onMessage(r);
        break;
      case "Metadata":
        out.metadata[r.name] = Object.fromEntries(r.metadata);
        break;
      case "Attachment":
        out.attachments[r.name] = r.mediaType;
        break;
      default:
        break;
    }
  };

  /** The whole file through McapStreamReader; returns whether it reached the footer. */
  const readStream = async () => {
    out.reader = "stream";
    const data = await readFile(path);
    const reader = new McapStreamReader({ decompressHandlers });
    const step = 1 << 20; // feed it as a network stream would, 1 MiB at a time
    for (let off = 0; off < data.byteLength; off += step) {
      reader.append(data.subarray(off, Math.min(off + step, data.byteLength)));
      for (let r; (r = reader.nextRecord()); ) {
        onStreamRecord(r);
      }
    }
    if (!reader.done()) {
      throw new Error(`file ends before its footer (${reader.bytesRemaining()} bytes left unparsed)`);
    }
  };

  const readIndexed = async () => {
    const { handle, readable } = await fileReadable(path);
    try {
      const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
      out.library = reader.header.library;
      if (reader.chunkIndexes.length === 0 && reader.statistics === undefined) {
        return false; // footer without summary: nothing to index from
      }
      out.has_summary = reader.statistics !== undefined;
      for (const s of reader.schemasById.values()) {
        addSchema(s);
      }
      for (const ch of reader.channelsById.values()) {
        addChannel(ch);
      }
      for await (const m of reader.readMetadata()) {
        out.metadata[m.name] = Object.fromEntries(m.metadata);
      }
      for await (const a of reader.readAttachments()) {
        out.attachments[a.name] = a.mediaType;
      }
      const started = out.metadata.run?.started_utc;
      if (started !== undefined) {
        start = nsFromRfc3339(started);
        if (start === undefined) {
          problem(`run metadata: started_utc ${JSON.stringify(started)} is not RFC 3339`);
        }
      } else {
        problem("no run metadata with started_utc");
      }
      let total = 0n;
      for await (const m of reader.readMessages()) {
        onMessage(m);
        total += 1n;
      }
      const st = reader.statistics;
      if (st) {
        if (st.messageCount !== total) {
          problem(`statistics: message_count ${st.messageCount}, read ${total}`);
        }
        for (const [id, n] of st.channelMessageCounts) {
          const ch = channels.get(id);
          const got = ch ? (out.topics[ch.topic] ?? 0) : 0;
          if (BigInt(got) !== n) {
            problem(`statistics: channel ${id} (${ch?.topic}) has ${n} messages, read ${got}`);
          }
        }
      }
      return true;
    } finally {
      await handle.close();
    }
  };

  const run = async () => {
    try {
      if (partial || !(await readIndexed())) {
        await readStream();
      }
    } catch (e) {
      // A file cut short ends with an error by design in --partial mode.
      out.error = `${e?.name ?? "Error"}: ${e?.message ?? e}`;
    }
    if (moreProblems > 0) {
      out.problems.push(`... and ${moreProblems} more problems`);
    }
    process.stdout.write(`${JSON.stringify(out)}\n`);
    const unreadable = out.error !== null && (!partial || out.library === null);
    process.exitCode = unreadable || out.problems.length > 0 ? 1 : 0;
  };
  return run();
}

await main();
