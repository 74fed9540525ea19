//! Recording benchmark: writer throughput and CPU share, reader throughput for an
//! hour-long recording, file size per hour — each with a baseline measured in the
//! same run.
//!
//! `cargo bench -p recording --bench recording` (release). Environment:
//! `RECORDING_BENCH_HOURS` (default 1) length of the reader test recording,
//! `RECORDING_BENCH_PACED_S` (default 10) length of the real-time 1 kHz run,
//! `RECORDING_BENCH_READ=FILE` only time reading FILE (for profiling the reader;
//! `RECORDING_BENCH_THREADS` sets the decoding threads),
//! `RECORDING_BENCH_KEEP=FILE` keep the hour-long recording as FILE.

use recording::*;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

const START: u64 = 1_700_000_000_000_000_000;

fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name).ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

/// A JSON object holding `seq` and `t`, the first two fields of the per-tick topics.
fn seq_t(seq: u64, t: f64) -> serde_json::Map<String, serde_json::Value> {
    let mut o = serde_json::Map::new();
    o.insert("seq".into(), serde_json::json!(seq));
    o.insert("t".into(), serde_json::json!(t));
    o
}

/// The same message as a serde_json value (for the serialisation baseline).
fn as_value(m: &Message, channels: &[String]) -> serde_json::Value {
    use serde_json::json;
    match m {
        Message::Sensors(s) => {
            let mut o = seq_t(s.seq, s.t);
            for (k, c) in channels.iter().enumerate() {
                o.insert(c.clone(), json!(s.values[k]));
            }
            serde_json::Value::Object(o)
        }
        Message::Command(c) => {
            let mut o = seq_t(c.seq, c.t);
            for (k, v) in VALVES.iter().enumerate() {
                o.insert(v.to_string(), json!(c.valves[k]));
            }
            o.insert("mode".into(), json!(c.mode.as_str()));
            if let Some(ts) = c.t_sent {
                o.insert("t_sent".into(), json!(ts));
            }
            serde_json::Value::Object(o)
        }
        Message::Controller(c) => json!({"seq": c.seq, "t": c.t, "x_ref": c.x_ref, "e": c.e, "u1": c.u1,
            "index": c.index, "v_sel": c.v_sel, "chamber_mode": c.chamber_mode.name(), "pumps": c.pumps.to_string()}),
        Message::Setpoint(s) => json!({"seq": s.seq, "t": s.t, "x_ref": s.x_ref, "F_L_set": s.f_l_set,
            "p_AC_set": s.p_ac_set, "p_BD_set": s.p_bd_set, "valve_cmd": s.valve_cmd}),
        Message::Event(e) => json!({"t": e.t, "kind": e.kind.as_str(), "name": e.name, "data": e.data}),
        Message::Health(h) => {
            let mut v = json!({"t": h.t, "period_p50_us": h.period_p50_us, "period_p99_us": h.period_p99_us,
            "period_max_us": h.period_max_us, "overruns": h.overruns, "dropped": h.dropped, "queue_depth": h.queue_depth});
            if let (Some(c), Some(o)) = (h.cost, v.as_object_mut()) {
                for (n, x) in recording::COST_FIELDS.iter().zip(c.values()) {
                    o.insert(n.to_string(), json!(x));
                }
            }
            v
        }
        Message::ValveEdge(e) => json!({"t": e.t, "valve": VALVES[usize::from(e.valve)], "state": e.state,
            "board": e.board, "t_board": e.t_board, "command_seq": e.command_seq, "t_sent": e.t_sent}),
    }
}

fn push_all(w: &mut RecordingWriter, msgs: impl Iterator<Item = Message>) -> u64 {
    let mut n = 0;
    for m in msgs {
        while w.free_slots() == 0 {
            std::hint::spin_loop();
            std::thread::yield_now();
        }
        w.push(m);
        n += 1;
    }
    n
}

fn mb(bytes: u64) -> f64 {
    bytes as f64 / 1e6
}

fn read_only(path: &str) {
    let threads = env_f64("RECORDING_BENCH_THREADS", 0.0) as usize;
    let t0 = Instant::now();
    let rec = Recording::open_with(path, &ReadOptions { threads, ..Default::default() }).unwrap();
    let t_tables = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let dfs = rec.dataframes().unwrap();
    let n: u64 = rec.topics.iter().map(|t| t.messages).sum();
    println!(
        "reader: {path}: Tables {t_tables:.2} s + DataFrames {:.2} s; {n} messages, {:.0} messages/s, {} frames",
        t1.elapsed().as_secs_f64(),
        n as f64 / t_tables,
        dfs.len()
    );
}

fn main() {
    if let Ok(p) = std::env::var("RECORDING_BENCH_READ") {
        return read_only(&p);
    }
    let dir = tempfile::tempdir().expect("tempdir");
    println!("# recording benchmark (messages = all six topics; per-tick topics are 4 of every ~4.0 messages)");

    // 1. Writer throughput, flat out, against serde_json serialisation of the same messages.
    let secs = 60.0;
    let run = synthetic::run(secs, START, 1);
    let msgs: Vec<Message> = run.messages().collect();
    let n = msgs.len() as u64;
    let path = dir.path().join("w.mcap");
    let mut w = RecordingWriter::create(&path, &run.metadata, &run.attachments, &run.channels).unwrap();
    let t0 = Instant::now();
    push_all(&mut w, msgs.iter().cloned());
    let summary = w.finish().unwrap();
    let wt = t0.elapsed().as_secs_f64();
    let writer_rate = n as f64 / wt;
    let values: Vec<serde_json::Value> = msgs.iter().map(|m| as_value(m, &run.channels)).collect();
    let mut buf = Vec::with_capacity(1024);
    let t0 = Instant::now();
    for v in &values {
        buf.clear();
        serde_json::to_writer(&mut buf, v).unwrap();
        std::hint::black_box(&buf);
    }
    let bt = t0.elapsed().as_secs_f64();
    let base_rate = n as f64 / bt;
    println!(
        "writer: {n} messages ({secs} s of 1 kHz run) in {wt:.3} s = {:.0} messages/s (target >= 100000)",
        writer_rate
    );
    println!(
        "  writer thread CPU {:.3} s = {:.2} us/message",
        summary.writer_cpu.unwrap_or_default().as_secs_f64(),
        summary.writer_cpu.unwrap_or_default().as_secs_f64() * 1e6 / n as f64
    );
    println!(
        "  baseline serde_json::to_writer of the same messages: {:.0} messages/s; writer / baseline = {:.2}",
        base_rate,
        writer_rate / base_rate
    );

    // Uncompressed MCAP with the mcap crate directly (no queue, no thread): container cost.
    let payloads: Vec<(usize, Vec<u8>)> =
        msgs.iter().zip(&values).map(|(m, v)| (m.topic_index(), serde_json::to_vec(v).unwrap())).collect();
    let raw = dir.path().join("raw.mcap");
    let t0 = Instant::now();
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&raw).unwrap());
        let mut mw = mcap::WriteOptions::new().compression(None).create(f).unwrap();
        let ids: Vec<u16> = Topic::ALL
            .iter()
            .map(|t| {
                let s = mw.add_schema(t.schema_name(), "jsonschema", b"{}").unwrap();
                mw.add_channel(s, t.name(), "json", &BTreeMap::new()).unwrap()
            })
            .collect();
        for (i, (k, p)) in payloads.iter().enumerate() {
            let h = mcap::records::MessageHeader {
                channel_id: ids[*k],
                sequence: i as u32,
                log_time: START + i as u64,
                publish_time: START + i as u64,
            };
            mw.write_to_known_channel(&h, p).unwrap();
        }
        mw.finish().unwrap();
    }
    let rt = t0.elapsed().as_secs_f64();
    let written = std::fs::metadata(&path).unwrap().len();
    let raw_len = std::fs::metadata(&raw).unwrap().len();
    println!(
        "  baseline uncompressed mcap::Writer, pre-serialised payloads: {:.0} messages/s; file {:.1} MB vs {:.1} MB zstd (ratio {:.1}x)",
        n as f64 / rt,
        mb(raw_len),
        mb(written),
        raw_len as f64 / written as f64
    );
    drop(values);
    drop(payloads);

    // 2. CPU share at 1 kHz, paced in real time.
    let paced = env_f64("RECORDING_BENCH_PACED_S", 10.0);
    let run = synthetic::run(paced, START, 2);
    let ticks: Vec<Vec<Message>> = (0..run.ticks).map(|i| run.tick(i)).collect();
    let path = dir.path().join("paced.mcap");
    let mut w = RecordingWriter::create(&path, &run.metadata, &run.attachments, &run.channels).unwrap();
    let t0 = Instant::now();
    let mut push_time = Duration::ZERO;
    let mut pushes = 0u64;
    for (i, tick) in ticks.into_iter().enumerate() {
        let due = t0 + Duration::from_micros(i as u64 * 1000);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let p0 = Instant::now();
        for m in tick {
            w.push(m);
            pushes += 1;
        }
        push_time += p0.elapsed();
    }
    let wall = t0.elapsed();
    let s = w.finish().unwrap();
    let cpu = s.writer_cpu.unwrap_or_default();
    println!(
        "paced 1 kHz, {paced} s: writer thread CPU {:.3} s over {:.3} s wall = {:.2} % of one core; producer push {:.0} ns/message; dropped {}",
        cpu.as_secs_f64(),
        wall.as_secs_f64(),
        100.0 * cpu.as_secs_f64() / wall.as_secs_f64(),
        push_time.as_nanos() as f64 / pushes as f64,
        s.dropped.iter().sum::<u64>()
    );

    // 3. Reader: one hour (or RECORDING_BENCH_HOURS) to tables and DataFrames.
    let hours = env_f64("RECORDING_BENCH_HOURS", 1.0);
    let run = synthetic::run(hours * 3600.0, START, 3);
    let path = match std::env::var("RECORDING_BENCH_KEEP") {
        Ok(p) => std::path::PathBuf::from(p),
        Err(_) => dir.path().join("hour.mcap"),
    };
    let mut w = RecordingWriter::create(&path, &run.metadata, &run.attachments, &run.channels).unwrap();
    let t0 = Instant::now();
    let n = push_all(&mut w, run.messages());
    w.finish().unwrap();
    let wt = t0.elapsed().as_secs_f64();
    let size = std::fs::metadata(&path).unwrap().len();
    println!(
        "{hours} h recording: {n} messages written in {wt:.1} s ({:.0} messages/s incl. generating them); file {:.1} MB = {:.1} MB per hour",
        n as f64 / wt,
        mb(size),
        mb(size) / hours
    );
    let t0 = Instant::now();
    let rec = Recording::open(&path).unwrap();
    let t_tables = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let dfs = rec.dataframes().unwrap();
    let t_df = t1.elapsed().as_secs_f64();
    let rows: usize = dfs.iter().map(|(_, d)| d.height()).sum();
    println!(
        "reader: whole file to Tables {t_tables:.2} s + DataFrames {t_df:.2} s = {:.2} s for {hours} h (target <= 10 s per hour); {:.0} messages/s; {rows} DataFrame rows",
        t_tables + t_df,
        n as f64 / t_tables
    );
    drop(dfs);
    drop(rec);
    // Baseline: the mcap crate iterating every message (decompression, no JSON).
    let t0 = Instant::now();
    let bytes = std::fs::read(&path).unwrap();
    let mut count = 0u64;
    let mut payload = 0u64;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        count += 1;
        payload += m.data.len() as u64;
    }
    let bt = t0.elapsed().as_secs_f64();
    println!(
        "  baseline mcap::MessageStream over the same file (read + decompress, no JSON): {bt:.2} s ({count} messages, {:.0} MB of JSON); reader / baseline = {:.2}",
        mb(payload),
        t_tables / bt
    );
    println!(
        "  compression: {:.1} MB JSON -> {:.1} MB file ({:.1}x)",
        mb(payload),
        mb(size),
        payload as f64 / size as f64
    );
}
