//! Tests of the recording module: round trip, crash/truncation, bad input, writer
//! policies (non-finite values, full queue, rotation), recovery, analysis helpers.
//! Interoperability with Python and the SIGKILL test live in `recording/tests/`.

use super::mcap_read::{decompress_chunk, op, parse_message, Records, Scanner, Step};
use super::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const START: u64 = 1_700_000_000_123_456_789;

fn write_run(path: &Path, seconds: f64) -> synthetic::SyntheticRun {
    let run = synthetic::run(seconds, START, 42);
    let mut w = RecordingWriter::create(path, &run.metadata, &run.attachments, &run.channels).unwrap();
    for m in run.messages() {
        assert!(w.push_waiting(m));
    }
    let s = w.finish().unwrap();
    assert_eq!(s.files, vec![path.to_path_buf()]);
    assert_eq!(s.dropped, [0; Topic::COUNT]);
    run
}

/// The run's messages by topic.
type ByTopic = (Vec<Sensors>, Vec<Command>, Vec<Controller>, Vec<Setpoint>, Vec<Event>, Vec<Health>, Vec<ValveEdge>);

fn split(run: &synthetic::SyntheticRun) -> ByTopic {
    let (mut s, mut c, mut k, mut p, mut e, mut h, mut v) = Default::default();
    for m in run.messages() {
        match m {
            Message::Sensors(x) => Vec::push(&mut s, x),
            Message::Command(x) => Vec::push(&mut c, x),
            Message::Controller(x) => Vec::push(&mut k, x),
            Message::Setpoint(x) => Vec::push(&mut p, x),
            Message::Event(x) => Vec::push(&mut e, x),
            Message::Health(x) => Vec::push(&mut h, x),
            Message::ValveEdge(x) => Vec::push(&mut v, x),
        }
    }
    (s, c, k, p, e, h, v)
}

#[test]
fn round_trip_60_s_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let run = write_run(&path, 60.0);
    assert!(path.exists());
    assert!(!dir.path().join("run.mcap.active").exists());
    let rec = Recording::open(&path).unwrap();
    let (s, c, k, p, e, h, v) = split(&run);
    assert_eq!(s.len(), 60_000);
    assert!(rec.complete);
    assert_eq!(rec.channels(), run.channels);
    assert_eq!(rec.metadata, run.metadata);
    assert_eq!(rec.attachments, run.attachments);
    assert!(rec.sensors_messages() == s, "sensors differ");
    assert_eq!(rec.commands().unwrap(), c);
    assert_eq!(rec.controllers().unwrap(), k);
    assert_eq!(rec.setpoints(), p);
    assert_eq!(rec.health_messages().unwrap(), h);
    assert!(h.iter().all(|m| m.cost.is_some()), "the tick costs are written");
    assert_eq!(rec.valve_edges().unwrap(), v);
    assert!(v.len() > 1000 && c.iter().all(|m| m.t_sent.is_some()), "edges and send times are written");
    assert_eq!(rec.events, e);
    let counts: BTreeMap<_, _> = rec.topics.iter().map(|t| (t.topic.clone(), t.messages)).collect();
    assert_eq!(counts["/bench/sensors"], 60_000);
    assert_eq!(counts["/bench/health"], 60);
    // Single-threaded decoding gives the same.
    let rec1 = Recording::open_with(&path, &ReadOptions { threads: 1, ..Default::default() }).unwrap();
    assert_eq!(rec1.sensors, rec.sensors);
    assert_eq!(rec1.events, rec.events);
    // Chunks hold at most 1 s of sample time, and are zstd.
    let chunks = chunk_table(&path);
    assert!(chunks.len() >= 60, "{} chunks", chunks.len());
    for ch in &chunks {
        assert!(ch.t_max - ch.t_min < 1.0, "chunk spans {} .. {}", ch.t_min, ch.t_max);
        assert_eq!(ch.compression, "zstd");
    }
}

struct ChunkInfo {
    start: u64,
    end: u64,
    messages: u64,
    t_min: f64,
    t_max: f64,
    compression: String,
}

/// Top-level chunks of a file with their message counts and time span.
fn chunk_table(path: &Path) -> Vec<ChunkInfo> {
    let mut sc = match Scanner::open(path) {
        Ok(s) => s,
        Err(_) => panic!("cannot open"),
    };
    let mut buf = Vec::new();
    let mut out = Vec::new();
    let mut scratch = Vec::new();
    let mut d = None;
    let start_s = START as f64 / 1e9;
    while let Step::Record { offset, op: o } = sc.next(&mut buf).unwrap() {
        if o == op::CHUNK {
            let compression = decompress_chunk(&buf, &mut scratch, &mut d).unwrap();
            let mut info =
                ChunkInfo { start: offset, end: sc.pos, messages: 0, t_min: f64::MAX, t_max: f64::MIN, compression };
            for r in Records::new(&scratch) {
                let (_, o, body) = r.unwrap();
                if o == op::MESSAGE {
                    let m = parse_message(body).unwrap();
                    info.messages += 1;
                    let t = m.log_time as f64 / 1e9 - start_s;
                    info.t_min = info.t_min.min(t);
                    info.t_max = info.t_max.max(t);
                }
            }
            out.push(info);
        }
        if o == op::DATA_END {
            break;
        }
    }
    out
}

fn truncated_copy(src: &Path, dir: &Path, len: u64) -> PathBuf {
    let data = std::fs::read(src).unwrap();
    let p = dir.join(format!("cut-{len}.mcap"));
    std::fs::write(&p, &data[..len as usize]).unwrap();
    p
}

#[test]
fn truncation_at_every_chunk_boundary_and_mid_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_run(&path, 6.0);
    let chunks = chunk_table(&path);
    let total: u64 = chunks.iter().map(|c| c.messages).sum();
    let full = Recording::open(&path).unwrap();
    assert_eq!(full.topics.iter().map(|t| t.messages).sum::<u64>(), total);
    let mut kept_before = 0;
    let mut done = std::collections::HashSet::new();
    for ch in chunks.iter() {
        let mid = ch.start + (ch.end - ch.start) / 2;
        for (cut, expect) in [(ch.start, kept_before), (mid, kept_before), (ch.end, kept_before + ch.messages)] {
            if !done.insert(cut) {
                continue;
            }
            let p = truncated_copy(&path, dir.path(), cut);
            match Recording::open(&p) {
                Err(RecordingError::Truncated { offset, kept, .. }) => {
                    assert_eq!(kept, expect, "strict, cut at {cut}");
                    assert!(offset <= cut);
                }
                other => panic!("cut at {cut}: expected Truncated, got {other:?}"),
            }
            let rec = Recording::open_partial(&p).unwrap();
            assert!(!rec.complete);
            assert!(rec.truncation.is_some());
            assert_eq!(rec.topics.iter().map(|t| t.messages).sum::<u64>(), expect, "lenient, cut at {cut}");
            // Sensors up to the cut are exactly the full file's first rows.
            let n = rec.sensors.len();
            assert_eq!(rec.sensors.t(), &full.sensors.t()[..n]);
            // And recovery turns it into a complete file with the same messages.
            let out = dir.path().join(format!("rec-{cut}.mcap"));
            let rep = recover(&p, Some(&out)).unwrap();
            assert_eq!(rep.messages, expect);
            let back = Recording::open(&out).unwrap();
            assert!(back.complete);
            assert_eq!(back.sensors, rec.sensors.clone());
            std::fs::remove_file(&p).unwrap();
        }
        kept_before += ch.messages;
    }
    // Cut inside the summary: data complete, file not.
    let len = std::fs::metadata(&path).unwrap().len();
    let p = truncated_copy(&path, dir.path(), len - 30);
    assert!(matches!(Recording::open(&p), Err(RecordingError::Truncated { kept, .. }) if kept == total));
    assert_eq!(Recording::open_partial(&p).unwrap().sensors, full.sensors);
}

#[test]
fn truncation_at_arbitrary_bytes_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_run(&path, 2.0);
    let total: u64 = Recording::open(&path).unwrap().topics.iter().map(|t| t.messages).sum();
    let len = std::fs::metadata(&path).unwrap().len();
    let data = std::fs::read(&path).unwrap();
    let p = dir.path().join("cut.mcap");
    let mut last = 0;
    for k in 0..300u64 {
        let cut = (k * 7919 * 104_729) % len;
        std::fs::write(&p, &data[..cut as usize]).unwrap();
        match Recording::open_partial(&p) {
            Ok(r) => {
                let n = r.topics.iter().map(|t| t.messages).sum::<u64>();
                assert!(n <= total, "{n} messages from a file of {total}");
                last = last.max(n);
            }
            Err(
                RecordingError::Metadata { .. } | RecordingError::Truncated { .. } | RecordingError::NotMcap { .. },
            ) => {}
            Err(e) => panic!("cut at {cut}: {e}"),
        }
    }
    assert!(last > 0);
}

#[test]
fn random_bytes_are_not_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("noise.mcap");
    let bytes: Vec<u8> = (0..10_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    std::fs::write(&p, &bytes).unwrap();
    assert!(matches!(Recording::open(&p), Err(RecordingError::NotMcap { .. })));
    assert!(matches!(recover(&p, Some(&dir.path().join("o.mcap"))), Err(RecordingError::NotMcap { .. })));
    // Magic, then noise: never a panic.
    let mut m = mcap_read::MAGIC.to_vec();
    m.extend_from_slice(&bytes);
    std::fs::write(&p, &m).unwrap();
    let e = Recording::open(&p).unwrap_err();
    assert!(matches!(e, RecordingError::Truncated { .. } | RecordingError::Corrupt { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("noise.mcap"), "{msg}");
}

#[test]
fn flipped_bytes_give_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_run(&path, 2.0);
    let data = std::fs::read(&path).unwrap();
    let chunks = chunk_table(&path);
    // A flipped byte inside a chunk's compressed data: Corrupt (CRC or zstd).
    let mut bad = data.clone();
    let at = (chunks[1].start + chunks[1].end) / 2;
    bad[at as usize] ^= 0x55;
    let p = dir.path().join("flip.mcap");
    std::fs::write(&p, &bad).unwrap();
    let e = Recording::open(&p).unwrap_err();
    assert!(matches!(e, RecordingError::Corrupt { .. }), "{e}");
    // Lenient reading skips that chunk and says so.
    let r = Recording::open_partial(&p).unwrap();
    assert_eq!(r.warnings.len(), 1, "{:?}", r.warnings);
    // Recovery drops it too.
    let rep = recover(&p, Some(&dir.path().join("flip-rec.mcap"))).unwrap();
    assert_eq!(rep.chunks_skipped, 1);
    // Many single flips: never a panic (Internal would mean a caught panic).
    for k in 0..200usize {
        let mut b = data.clone();
        let i = 8 + (k * 104_729) % (data.len() - 8);
        b[i] = b[i].wrapping_add(1 + k as u8);
        std::fs::write(&p, &b).unwrap();
        for opts in [ReadOptions::default(), ReadOptions { allow_truncated: true, threads: 1 }] {
            if let Err(RecordingError::Internal { detail, .. }) = Recording::open_with(&p, &opts) {
                panic!("flip at {i}: panic inside: {detail}");
            }
        }
    }
}

/// Writes a file with the `mcap` crate directly, as another program would:
/// `(topic, schema name, schema encoding, message encoding)` and messages by topic
/// index. No chunking when `chunked` is false, no summary when `summary` is false.
fn raw_file(
    path: &Path,
    topics: &[(&str, &str, &str, &str)],
    messages: &[(usize, String)],
    chunked: bool,
    summary: bool,
) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut opts = mcap::WriteOptions::new().use_chunks(chunked).compression_threads(0);
    if !summary {
        opts = opts.emit_summary_records(false).emit_summary_offsets(false);
    }
    let mut w = opts.create(f).unwrap();
    let run = synthetic::run(1.0, START, 1);
    w.write_metadata(&mcap::records::Metadata { name: "run".into(), metadata: run.metadata.to_map() }).unwrap();
    let mut ids = Vec::new();
    for (topic, sname, senc, menc) in topics {
        let sid = w.add_schema(sname, senc, b"{\"type\":\"object\"}").unwrap();
        ids.push(w.add_channel(sid, topic, menc, &BTreeMap::new()).unwrap());
    }
    for (i, (k, text)) in messages.iter().enumerate() {
        let h = mcap::records::MessageHeader {
            channel_id: ids[*k],
            sequence: i as u32,
            log_time: START + i as u64,
            publish_time: START + i as u64,
        };
        w.write_to_known_channel(&h, text.as_bytes()).unwrap();
    }
    w.finish().unwrap();
}

fn sensor_msg(i: usize) -> String {
    format!("{{\"seq\": {i}, \"t\": {}, \"p_A\": {}.5, \"x\": 0.1}}", i as f64 * 0.001, 100000 + i)
}

const SENSORS: (&str, &str, &str, &str) = ("/bench/sensors", "deha.Sensors", "jsonschema", "json");
const COMMAND: (&str, &str, &str, &str) = ("/bench/command", "deha.Command", "jsonschema", "json");

#[test]
fn other_writers_files_are_read_with_or_without_summary_or_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let msgs: Vec<(usize, String)> = (0..50).map(|i| (0, sensor_msg(i))).collect();
    for (chunked, summary) in [(true, true), (true, false), (false, true), (false, false)] {
        let p = dir.path().join(format!("o-{chunked}-{summary}.mcap"));
        raw_file(&p, &[SENSORS], &msgs, chunked, summary);
        let r = Recording::open(&p).unwrap();
        assert_eq!(r.sensors.len(), 50);
        assert_eq!(r.sensors.require("p_A").unwrap()[3], 100003.5);
        assert_eq!(r.sensors.seq()[49], 49);
    }
}

#[test]
fn wrong_schema_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let msgs = vec![(0, sensor_msg(0))];
    for bad in [
        ("/bench/sensors", "deha.Command", "jsonschema", "json"),
        ("/bench/sensors", "deha.Sensors", "protobuf", "json"),
        ("/bench/sensors", "deha.Sensors", "jsonschema", "cbor"),
    ] {
        let p = dir.path().join("ws.mcap");
        raw_file(&p, &[bad], &msgs, true, true);
        match Recording::open(&p) {
            Err(RecordingError::WrongSchema { topic, detail, .. }) => {
                assert_eq!(topic, "/bench/sensors");
                assert!(!detail.is_empty());
            }
            other => panic!("{bad:?}: {other:?}"),
        }
        // Also without summary (channels found inside the data).
        raw_file(&p, &[bad], &msgs, true, false);
        assert!(matches!(Recording::open(&p), Err(RecordingError::WrongSchema { .. })));
    }
}

#[test]
fn missing_required_field_names_field_and_index() {
    let dir = tempfile::tempdir().unwrap();
    let full = |i: usize| {
        let mut s = format!("{{\"seq\":{i},\"t\":{}", i as f64 * 0.001);
        for v in VALVES {
            s.push_str(&format!(",\"{v}\":0"));
        }
        s + ",\"mode\":\"run\"}"
    };
    let mut msgs: Vec<(usize, String)> = (0..10).map(|i| (0, full(i))).collect();
    msgs[7].1 = msgs[7].1.replace(",\"V_PB\":0", "");
    let p = dir.path().join("mf.mcap");
    raw_file(&p, &[COMMAND], &msgs, true, true);
    match Recording::open(&p) {
        Err(RecordingError::MissingField { topic, field, index, .. }) => {
            assert_eq!((topic.as_str(), field.as_str(), index), ("/bench/command", "V_PB", 7));
        }
        other => panic!("{other:?}"),
    }
    // No seq at all.
    msgs[7].1 = "{\"t\":0.007,\"mode\":\"run\"}".into();
    raw_file(&p, &[COMMAND], &msgs, true, true);
    assert!(matches!(Recording::open(&p), Err(RecordingError::MissingField { field, index: 7, .. }) if field == "seq"));
    // A valve of 2 and a mode of "fast" are invalid values.
    msgs[7].1 = full(7).replace("\"V_PA\":0", "\"V_PA\":2");
    raw_file(&p, &[COMMAND], &msgs, true, true);
    assert!(matches!(Recording::open(&p), Err(RecordingError::InvalidValue { field, .. }) if field == "V_PA"));
    msgs[7].1 = full(7).replace("\"run\"", "\"fast\"");
    raw_file(&p, &[COMMAND], &msgs, true, true);
    assert!(matches!(Recording::open(&p), Err(RecordingError::InvalidValue { field, .. }) if field == "mode"));
    // A string where a number goes: wrong type.
    msgs[7].1 = full(7).replace("\"t\":0.007", "\"t\":\"0.007\"");
    raw_file(&p, &[COMMAND], &msgs, true, true);
    assert!(matches!(Recording::open(&p), Err(RecordingError::WrongType { field, index: 7, .. }) if field == "t"));
    // Not JSON at all.
    msgs[7].1 = "{\"seq\":7,".into();
    raw_file(&p, &[COMMAND], &msgs, true, true);
    assert!(matches!(Recording::open(&p), Err(RecordingError::BadJson { index: 7, .. })));
}

#[test]
fn nan_in_a_field_is_not_finite_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nan.mcap");
    for (token, want) in [("NaN", "NaN"), ("Infinity", "Infinity"), ("-Infinity", "-Infinity"), ("null", "null")] {
        let mut msgs: Vec<(usize, String)> = (0..5).map(|i| (0, sensor_msg(i))).collect();
        msgs[3].1 = msgs[3].1.replace("100003.5", token);
        raw_file(&p, &[SENSORS], &msgs, true, true);
        match Recording::open(&p) {
            Err(RecordingError::NotFinite { field, index, token, topic, .. }) => {
                assert_eq!((field.as_str(), index, token.as_str(), topic.as_str()), ("p_A", 3, want, "/bench/sensors"));
            }
            other => panic!("{token}: {other:?}"),
        }
    }
}

#[test]
fn missing_run_metadata_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nometa.mcap");
    let mut w = mcap::WriteOptions::new()
        .compression_threads(0)
        .create(std::io::BufWriter::new(std::fs::File::create(&p).unwrap()))
        .unwrap();
    w.write_metadata(&mcap::records::Metadata {
        name: "run".into(),
        metadata: [("operator".to_string(), "x".to_string())].into(),
    })
    .unwrap();
    w.finish().unwrap();
    drop(w);
    let e = Recording::open(&p).unwrap_err();
    assert!(matches!(&e, RecordingError::Metadata { detail, .. } if detail.contains("started_utc")), "{e}");
}

#[test]
fn non_finite_values_are_omitted_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fault.mcap");
    let run = synthetic::run(1.0, START, 3);
    let chans = vec!["p_A".to_string(), "x".to_string()];
    let mut w = RecordingWriter::create(&path, &run.metadata, &[], &chans).unwrap();
    for i in 0..100u64 {
        let t = i as f64 * 0.001;
        let pa = if (10..20).contains(&i) { f64::NAN } else { 1e5 };
        let x = if i == 50 { f64::INFINITY } else { 0.1 };
        w.push(Sensors::new(i, t, &[pa, x]));
        let bad = if i == 30 { f64::NAN } else { 0.2 };
        w.push(Controller {
            seq: i,
            t,
            x_ref: bad,
            e: 0.0,
            u1: 0.0,
            index: 1,
            v_sel: 0.0,
            chamber_mode: ChamberMode::Stop,
            pumps: Pumps(0),
        });
        w.push(Setpoint { seq: i, t, x_ref: Some(bad), ..Default::default() });
    }
    w.finish().unwrap();
    let rec = Recording::open(&path).unwrap();
    let pa = rec.sensors.require("p_A").unwrap();
    assert_eq!(pa.iter().filter(|v| v.is_nan()).count(), 10);
    assert!(pa[10].is_nan() && pa[19].is_nan() && !pa[20].is_nan());
    assert!(rec.sensors.require("x").unwrap()[50].is_nan());
    let names: Vec<(&str, EventKind)> = rec.events.iter().map(|e| (e.name.as_str(), e.kind)).collect();
    assert_eq!(names.iter().filter(|n| n.0 == "sensor_fault").count(), 2, "{names:?}");
    assert_eq!(names.iter().filter(|n| n.0 == "sensor_fault_cleared").count(), 2);
    let f = rec.events.iter().find(|e| e.name == "sensor_fault").unwrap();
    assert_eq!(f.kind, EventKind::Warning);
    assert_eq!(f.data["channel"], "p_A");
    assert_eq!(f.data["value"], "NaN");
    assert_eq!(f.data["seq"], 10);
    let cleared = rec.events.iter().find(|e| e.name == "sensor_fault_cleared").unwrap();
    assert_eq!(cleared.data["samples"], 10);
    // Controller message 30 dropped, setpoint field omitted.
    assert_eq!(rec.controller.len(), 99);
    assert_eq!(rec.setpoint.len(), 100);
    assert!(rec.setpoint.require("x_ref").unwrap()[30].is_nan());
    assert!(rec.events.iter().any(|e| e.name == "non_finite_value" && e.data["topic"] == "/bench/controller"));
}

#[test]
fn full_queue_is_counted_reported_and_never_blocks() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    let run = synthetic::run(1.0, START, 3);
    let opts =
        WriterOptions { queue_capacity: 16, poll_interval: std::time::Duration::from_millis(20), ..Default::default() };
    let mut w = RecordingWriter::create_with(&path, &run.metadata, &[], &run.channels, opts).unwrap();
    let mut refused = 0;
    for i in 0..5000u64 {
        if !w.push(Sensors::new(i, i as f64 * 1e-3, &[1.0; 17])) {
            refused += 1;
        }
    }
    assert!(refused > 0);
    assert_eq!(w.dropped(), refused);
    while w.queue_depth() > 0 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(std::time::Duration::from_millis(50));
    assert!(w.push(Sensors::new(5000, 5.0, &[1.0; 17])));
    assert!(w.push(Health { t: 5.0, queue_depth: w.queue_depth() as u64, ..Default::default() }));
    let s = w.finish().unwrap();
    assert_eq!(s.dropped[0], refused);
    let rec = Recording::open(&path).unwrap();
    assert_eq!(rec.sensors.len() as u64, 5001 - refused);
    let reported: u64 =
        rec.events.iter().filter(|e| e.name == "logger_queue_full").map(|e| e.data["dropped"].as_u64().unwrap()).sum();
    assert_eq!(reported, refused);
    assert_eq!(rec.health_messages().unwrap()[0].dropped, refused);
    // The samples refused are exactly the gaps in seq.
    let missing: u64 = rec.sensors.seq_gaps().iter().map(|(a, b)| b - a - 1).sum();
    assert_eq!(missing, refused);
}

#[test]
fn rotation_splits_long_runs_into_parts() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.mcap");
    let run = synthetic::run(5.0, START, 3);
    let opts = WriterOptions { rotate_after_s: Some(2.0), ..Default::default() };
    let mut w = RecordingWriter::create_with(&path, &run.metadata, &run.attachments, &run.channels, opts).unwrap();
    for m in run.messages() {
        w.push_waiting(m);
    }
    let s = w.finish().unwrap();
    assert_eq!(s.files, vec![path.clone(), part_path(&path, 2), part_path(&path, 3)]);
    let mut total = 0;
    for (k, f) in s.files.iter().enumerate() {
        let r = Recording::open(f).unwrap();
        total += r.sensors.len();
        assert_eq!(r.attachments.len(), 3);
        if k > 0 {
            assert_eq!(r.metadata.extra["part"], (k + 1).to_string());
        }
    }
    assert_eq!(total, 5000);
    assert!(dir.path().join("long.part002.mcap").exists());
}

#[test]
fn writer_refuses_to_overwrite_and_checks_channels() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    let run = synthetic::run(0.1, START, 3);
    std::fs::write(&path, b"x").unwrap();
    assert!(matches!(
        RecordingWriter::create(&path, &run.metadata, &[], &run.channels),
        Err(RecordingError::AlreadyExists { .. })
    ));
    let p2 = dir.path().join("y.mcap");
    for bad in [vec!["t".to_string()], vec!["a".into(), "a".into()], (0..40).map(|i| format!("c{i}")).collect()] {
        assert!(matches!(
            RecordingWriter::create(&p2, &run.metadata, &[], &bad),
            Err(RecordingError::InvalidInput { .. })
        ));
    }
    let mut md = run.metadata.clone();
    md.started_utc = "now".into();
    assert!(matches!(RecordingWriter::create(&p2, &md, &[], &run.channels), Err(RecordingError::InvalidInput { .. })));
}

#[test]
fn dropped_writer_still_closes_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.mcap");
    let run = synthetic::run(0.1, START, 3);
    {
        let mut w = RecordingWriter::create(&path, &run.metadata, &[], &run.channels).unwrap();
        w.push(Sensors::new(0, 0.0, &[1.0; 17]));
    }
    assert_eq!(Recording::open(&path).unwrap().sensors.len(), 1);
}

#[test]
fn recover_leftovers_rebuilds_active_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_run(&path, 3.0);
    let chunks = chunk_table(&path);
    let cut = chunks[3].start + 100;
    let data = std::fs::read(&path).unwrap();
    let active = dir.path().join("left.mcap.active");
    std::fs::write(&active, &data[..cut as usize]).unwrap();
    let reports = recover_leftovers(dir.path()).unwrap();
    assert_eq!(reports.len(), 1);
    let rep = reports[0].as_ref().unwrap();
    assert_eq!(rep.output, dir.path().join("left.mcap"));
    assert_eq!(rep.messages, chunks[..3].iter().map(|c| c.messages).sum::<u64>());
    assert_eq!(rep.truncated_at, Some(chunks[3].start));
    assert!(!active.exists());
    assert!(dir.path().join("left.mcap.crashed").exists());
    assert!(Recording::open(dir.path().join("left.mcap")).unwrap().complete);
    // Default output: strip .active; refuses to overwrite.
    assert_eq!(default_recover_output(Path::new("a/b.mcap.active")), Some(PathBuf::from("a/b.mcap")));
    assert!(matches!(recover(&path, Some(&path)), Err(RecordingError::InvalidInput { .. })));
    assert!(matches!(recover(&path, None), Err(RecordingError::InvalidInput { .. })));
}

#[test]
fn phases_slices_and_joins() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_run(&path, 12.0);
    let rec = Recording::open(&path).unwrap();
    let ph = rec.phases();
    assert_eq!(ph.len(), 3);
    assert_eq!(ph[0].experiment(), Some("friction"));
    assert_eq!(ph[0].str("direction"), Some("+"));
    assert_eq!(ph[1].f64("p_AC"), Some(5.1e6));
    assert_eq!(ph[0].t_start, 0.1);
    assert_eq!(ph[0].t_end, Some(4.0));
    assert_eq!(ph[2].t_end, None); // 10.1 s .. end of the run at 12 s: never closed
    let w = rec.sensors.in_phase(&ph[0]);
    assert_eq!(w.len(), 3901);
    assert_eq!(w.t()[0], 0.1);
    assert_eq!(*w.t().last().unwrap(), 4.0);
    assert_eq!(rec.sensors.between(1.0, 2.0).len(), 1000);
    let j = rec.sensors.join_seq(&rec.setpoint).unwrap();
    assert_eq!(j.len(), rec.sensors.len());
    assert!(j.f64("x_ref").is_some() && j.f64("p_A").is_some());
    let j2 = rec.controller.join_seq(&rec.setpoint).unwrap();
    assert!(j2.f64("setpoint.x_ref").is_some());
    assert_eq!(j2.f64("setpoint.x_ref").unwrap(), j2.f64("x_ref").unwrap());
    let a = rec.sensors.join_asof(&rec.health);
    let p50 = a.f64("period_p50_us").unwrap();
    assert!(p50[998].is_nan() && !p50[999].is_nan());
    assert!(rec.sensors.require("nope").unwrap_err().to_string().contains("p_A"));
}

#[cfg(feature = "polars")]
#[test]
fn dataframes_and_export() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    write_run(&path, 3.0);
    let rec = Recording::open(&path).unwrap();
    let df = rec.sensors.to_dataframe().unwrap();
    assert_eq!(df.height(), 3000);
    assert_eq!(df.width(), 2 + 17);
    let cmd = rec.command.to_dataframe().unwrap();
    assert_eq!(cmd.column("V_PA").unwrap().dtype(), &polars::prelude::DataType::Int64);
    assert_eq!(cmd.column("mode").unwrap().dtype(), &polars::prelude::DataType::String);
    let sp = rec.setpoint.to_dataframe().unwrap();
    assert_eq!(sp.column("x_ref").unwrap().null_count(), 0);
    let ev = events_dataframe(&rec.events).unwrap();
    assert_eq!(ev.height(), rec.events.len());
    assert_eq!(phases_dataframe(&rec.events).unwrap().height(), 1);
    for (fmt, ext) in [(ExportFormat::Csv, "csv"), (ExportFormat::Parquet, "parquet")] {
        let out = dir.path().join(ext);
        let files = export(&rec, fmt, &out).unwrap();
        assert_eq!(files.len(), 7);
        assert!(out.join(format!("sensors.{ext}")).exists());
        assert!(out.join(format!("valve_edges.{ext}")).exists());
    }
    let csv = std::fs::read_to_string(dir.path().join("csv/command.csv")).unwrap();
    assert!(csv.lines().next().unwrap().starts_with("seq,t,V_PA,V_RA"));
    assert_eq!(csv.lines().count(), 3001);
}

#[test]
fn an_observer_sees_every_message_exactly_as_written() {
    type Seen = Vec<(String, u32, u64, Vec<u8>)>;
    struct Tap(std::sync::Arc<std::sync::Mutex<Seen>>);
    impl Observer for Tap {
        fn written(&mut self, topic: Topic, sequence: u32, log_time: u64, payload: &[u8]) {
            self.0.lock().unwrap().push((topic.name().to_string(), sequence, log_time, payload.to_vec()));
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("observed.mcap");
    let run = synthetic::run(2.0, START, 5);
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let tap = Box::new(Tap(std::sync::Arc::clone(&seen)));
    let mut w = RecordingWriter::create_observed(
        &path,
        &run.metadata,
        &run.attachments,
        &run.channels,
        WriterOptions::default(),
        Some(tap),
    )
    .unwrap();
    for m in run.messages() {
        assert!(w.push_waiting(m));
    }
    assert!(w.push_waiting(Health { t: 2.0, live_clients: Some(3), live_dropped: Some(7), ..Default::default() }));
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let file: Seen = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.sequence, m.log_time, m.data.into_owned())
        })
        .collect();
    assert!(file.len() > 8000, "{} messages", file.len());
    assert!(*seen.lock().unwrap() == file, "the observer saw the file's messages, in order, byte for byte");
    let rec = Recording::open(&path).unwrap();
    let h = rec.health_messages().unwrap();
    assert_eq!((h.last().unwrap().live_clients, h.last().unwrap().live_dropped), (Some(3), Some(7)));
    assert_eq!((h[0].live_clients, h[0].live_dropped), (None, None), "absent when the live view is off");
}
