//! The live view (`--live`, issue 16) as a viewer and a technician meet it: the
//! address it binds, bad addresses, five viewers with one stalled against the loop's
//! timing and the recording, and a viewer that stays connected across the runs of
//! `daq serve`. The viewers here are plain WebSocket clients (tungstenite) speaking
//! `foxglove.websocket.v1`; the independent Python client is in `tests/live_view.rs`.

mod common;

use common::{daq, steps_experiment, ufsc};
use serde_json::{json, Value};
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::process::{Child, Command as Process, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

/// A `daq run` child whose stderr is read line by line on a thread.
struct Run {
    child: Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Run {
    fn start(args: &[&std::ffi::OsStr]) -> Run {
        let mut c = Process::new(env!("CARGO_BIN_EXE_daq"));
        c.arg("run").args(args).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::piped());
        let mut child = c.spawn().expect("daq run starts");
        let err = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(err).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        Run { child, lines, seen: Vec::new() }
    }

    /// The live view's address, from the line `daq run: live view on ws://ADDR ...`.
    fn live_addr(&mut self) -> SocketAddr {
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            match self.lines.recv_timeout(Duration::from_millis(100)) {
                Ok(l) => {
                    let found = l.split("live view on ws://").nth(1).and_then(|r| r.split_whitespace().next());
                    let found = found.and_then(|a| a.parse().ok());
                    self.seen.push(l);
                    if let Some(a) = found {
                        return a;
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
        }
        panic!("daq run never said where the live view listens:\n{}", self.seen.join("\n"));
    }

    /// Waits for the run to end; its exit status and all of its stderr.
    fn finish(mut self) -> (std::process::ExitStatus, String) {
        let status = self.child.wait().unwrap();
        self.seen.extend(self.lines.iter());
        (status, self.seen.join("\n"))
    }
}

/// A number in the summary line after `key` (`p99 1012 µs` -> 1012).
fn summary_number(stderr: &str, key: &str) -> f64 {
    let line = stderr.lines().find(|l| l.contains(" samples, ")).unwrap_or_else(|| panic!("no summary in:\n{stderr}"));
    let after = line.split(key).nth(1).unwrap_or_else(|| panic!("no {key:?} in {line}"));
    after.split_whitespace().next().and_then(|w| w.parse().ok()).unwrap_or_else(|| panic!("{key} in {line}"))
}

/// The overrun count of the summary line (`, 3 overrun(s),`).
fn summary_overruns(stderr: &str) -> f64 {
    let line = stderr.lines().find(|l| l.contains(" samples, ")).unwrap();
    let before = line.split(" overrun(s)").next().unwrap();
    before.rsplit(' ').next().and_then(|w| w.parse().ok()).unwrap_or_else(|| panic!("overruns in {line}"))
}

/// A viewer: the WebSocket handshake with the Foxglove subprotocol, then serverInfo
/// and the advertised channels (topic -> id).
struct Viewer {
    ws: tungstenite::WebSocket<TcpStream>,
    info: Value,
    channels: HashMap<String, (u64, Value)>,
}

impl Viewer {
    fn connect(addr: SocketAddr) -> Viewer {
        Self::connect_with(addr, |_| {})
    }

    fn connect_with(addr: SocketAddr, prepare: impl FnOnce(&TcpStream)) -> Viewer {
        let stream = TcpStream::connect(addr).expect("the live view accepts a connection");
        prepare(&stream);
        let mut req = format!("ws://{addr}/").into_client_request().unwrap();
        req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.websocket.v1".parse().unwrap());
        let (ws, resp) = tungstenite::client::client(req, stream).expect("handshake");
        assert_eq!(
            resp.headers().get("sec-websocket-protocol").and_then(|v| v.to_str().ok()),
            Some("foxglove.websocket.v1"),
            "the server selects the Foxglove subprotocol"
        );
        let mut v = Viewer { ws, info: Value::Null, channels: HashMap::new() };
        let info = v.next_text();
        assert_eq!(info["op"], "serverInfo", "{info}");
        v.info = info;
        let adv = v.next_text();
        v.advertised(&adv);
        v
    }

    fn advertised(&mut self, adv: &Value) {
        assert_eq!(adv["op"], "advertise", "{adv}");
        for c in adv["channels"].as_array().unwrap() {
            self.channels.insert(c["topic"].as_str().unwrap().to_string(), (c["id"].as_u64().unwrap(), c.clone()));
        }
    }

    fn next_text(&mut self) -> Value {
        loop {
            match self.ws.read().expect("a message") {
                Message::Text(t) => return serde_json::from_str(t.as_str()).unwrap(),
                Message::Binary(_) => {}
                _ => {}
            }
        }
    }

    fn subscribe(&mut self, topics: &[&str]) {
        let subs: Vec<Value> = topics
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let (id, _) = self.channels.get(*t).unwrap_or_else(|| panic!("{t} advertised: {:?}", self.channels));
                json!({"id": i, "channelId": id})
            })
            .collect();
        self.send(json!({"op": "subscribe", "subscriptions": subs}));
    }

    fn send(&mut self, v: Value) {
        self.ws.send(Message::text(v.to_string())).unwrap();
    }
}

/// What a reading viewer received: per subscription id, the messages' JSON.
#[derive(Default, Debug)]
struct Received {
    by_sub: HashMap<u32, Vec<Value>>,
    texts: Vec<Value>,
}

/// Reads until the server closes the connection; returns what arrived.
fn read_all(mut v: Viewer) -> Received {
    let mut r = Received::default();
    loop {
        match v.ws.read() {
            Ok(Message::Binary(b)) => {
                assert_eq!(b[0], 0x01, "messageData opcode");
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let payload: Value = serde_json::from_slice(&b[13..]).expect("a JSON payload");
                r.by_sub.entry(sub).or_default().push(payload);
            }
            Ok(Message::Text(t)) => {
                let m: Value = serde_json::from_str(t.as_str()).unwrap();
                if m["op"] == "advertise" {
                    v.advertised(&m);
                }
                r.texts.push(m);
            }
            Ok(_) => {}
            Err(_) => return r,
        }
    }
}

const RUN_SECONDS: f64 = 5.0;

fn run_args(exp: &Path, out: &Path, speed: &str, extra: &[&str]) -> Vec<std::ffi::OsString> {
    let mut a: Vec<std::ffi::OsString> = vec![
        "--rig".into(),
        ufsc().into(),
        "--experiment".into(),
        exp.into(),
        "--out".into(),
        out.into(),
        "--seed".into(),
        "7".into(),
        "--speed".into(),
        speed.into(),
    ];
    a.extend(extra.iter().map(Into::into));
    a
}

fn os(v: &[std::ffi::OsString]) -> Vec<&std::ffi::OsStr> {
    v.iter().map(|s| s.as_os_str()).collect()
}

/// One realtime run, no live view: (p99 µs, overruns, stderr).
fn baseline(exp: &Path, out: &Path) -> (f64, f64) {
    let (st, err) = Run::start(&os(&run_args(exp, out, "realtime", &[]))).finish();
    assert!(st.success(), "{err}");
    (summary_number(&err, "p99 "), summary_overruns(&err))
}

#[test]
fn five_viewers_one_stalled_leave_the_loop_and_the_recording_as_they_were() {
    let dir = tempfile::tempdir().unwrap();
    let exp = steps_experiment(dir.path(), "steps", RUN_SECONDS);
    let (a, b, c) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"), dir.path().join("c.mcap"));

    let (p99_a, over_a) = baseline(&exp, &a);

    let mut run = Run::start(&os(&run_args(&exp, &b, "realtime", &["--live", "127.0.0.1:0"])));
    let addr = run.live_addr();
    // The stalled viewer: subscribes to everything at full rate, never reads, with a
    // small receive buffer so the server's side fills within the run.
    let mut stalled = Viewer::connect_with(addr, |s| {
        use std::os::fd::AsRawFd;
        let v: libc::c_int = 4096;
        // SAFETY: a valid socket and a c_int option.
        unsafe {
            libc::setsockopt(
                s.as_raw_fd(),
                libc::SOL_SOCKET,
                libc::SO_RCVBUF,
                (&v as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            );
        }
    });
    // The sensors channel is advertised when the run starts.
    while !stalled.channels.contains_key("/bench/sensors/full_rate") {
        let m = stalled.next_text();
        if m["op"] == "advertise" {
            stalled.advertised(&m);
        }
    }
    let all: Vec<String> = stalled.channels.keys().cloned().collect();
    stalled.subscribe(&all.iter().map(String::as_str).collect::<Vec<_>>());
    let readers: Vec<_> = (0..4)
        .map(|_| {
            let mut v = Viewer::connect(addr);
            std::thread::spawn(move || {
                while !v.channels.contains_key("/bench/sensors") {
                    let m = v.next_text();
                    if m["op"] == "advertise" {
                        v.advertised(&m);
                    }
                }
                v.subscribe(&["/bench/sensors", "/bench/events", "/bench/health", "/bench/controller"]);
                read_all(v)
            })
        })
        .collect();
    let (st, err_b) = run.finish();
    assert!(st.success(), "{err_b}");
    drop(stalled);
    let received: Vec<Received> = readers.into_iter().map(|h| h.join().unwrap()).collect();
    let (p99_b, over_b) = (summary_number(&err_b, "p99 "), summary_overruns(&err_b));

    let (p99_c, over_c) = baseline(&exp, &c);

    // Timing: against the worse of the two runs without viewers around it (the
    // machine's load drifts over a test); within 5 %, or 50 µs of the p99 (one OS
    // scheduling hiccup on a loaded 2-core machine) and 0.1 % of the ticks in overruns
    // (a baseline of 0 overruns would otherwise fail on the first late wake-up).
    let ticks = RUN_SECONDS * 1000.0;
    let (p99_base, over_base) = (p99_a.max(p99_c), over_a.max(over_c));
    eprintln!(
        "p99: without {p99_a} / {p99_c} µs, with 5 viewers {p99_b} µs; overruns: {over_a} / {over_c}, with {over_b}"
    );
    assert!(
        p99_b <= p99_base + (0.05 * p99_base).max(50.0),
        "p99 {p99_b} µs with viewers against {p99_base} µs without\n{err_b}"
    );
    assert!(
        over_b <= over_base + (0.05 * over_base).max(0.001 * ticks),
        "{over_b} overruns with viewers against {over_base} without\n{err_b}"
    );

    // The stalled viewer's losses are counted: in the health topic and by daq run.
    let rb = recording::Recording::open(&b).unwrap();
    let health = rb.health_messages().unwrap();
    let last = health.last().expect("health messages");
    let dropped = last.live_dropped.expect("live_dropped in /bench/health with --live");
    assert!(dropped > 0, "the stalled viewer lost messages, counted: {health:?}");
    assert!(health.iter().any(|h| h.live_clients == Some(5)), "five viewers seen: {health:?}");
    let said = err_b
        .lines()
        .find_map(|l| l.split("live view: ").nth(1))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse::<u64>().ok())
        .unwrap_or_else(|| panic!("daq run reports the live drops:\n{err_b}"));
    assert!(said >= dropped, "daq run says {said}, health {dropped}");
    eprintln!("stalled viewer: {dropped} message(s) dropped by the last health message, {said} by the end");

    // The reading viewers got the decimated samples in order, and the run's end.
    for r in &received {
        let seqs: Vec<u64> = r.by_sub[&0].iter().map(|m| m["seq"].as_u64().unwrap()).collect();
        assert!(seqs.windows(2).all(|w| w[1] > w[0]), "in order");
        assert!(seqs.iter().all(|s| s % 10 == 0), "every 10th sample at 100 Hz");
        let span = (seqs.last().unwrap() - seqs[0]) / 10 + 1;
        assert!(seqs.len() as f64 >= 0.95 * span as f64, "{} of {span} decimated samples", seqs.len());
        eprintln!("reading viewer: {} of {span} decimated sensor samples", seqs.len());
        assert!(r.by_sub[&1].iter().any(|e| e["kind"] == "run_end"), "run_end reached the viewer");
    }

    // The recording is complete, message for message, as without viewers.
    let ra = recording::Recording::open(&a).unwrap();
    for (x, y) in [
        (&ra.sensors, &rb.sensors),
        (&ra.command, &rb.command),
        (&ra.controller, &rb.controller),
        (&ra.setpoint, &rb.setpoint),
        (&ra.health, &rb.health),
    ] {
        assert_eq!(x.len(), y.len(), "{}: as many messages with viewers as without", x.topic());
        assert!(y.seq_gaps().is_empty(), "{}: no gaps", y.topic());
    }
    assert_eq!(rb.sensors.len() as f64, ticks);
    // The set points do not depend on the plant: equal value for value.
    assert_eq!(ra.setpoint.f64("x_ref"), rb.setpoint.f64("x_ref"));
    let kinds = |r: &recording::Recording| r.events.iter().map(|e| (e.kind, e.name.clone())).collect::<Vec<_>>();
    assert_eq!(kinds(&ra), kinds(&rb), "the same events");
    assert!(rb.health_messages().unwrap().iter().all(|h| h.dropped == 0), "the recording dropped nothing");
}

#[test]
fn at_full_speed_the_recording_with_a_stalled_viewer_equals_the_one_without() {
    // At --speed max the virtual rig is deterministic: every payload can be compared.
    let dir = tempfile::tempdir().unwrap();
    let exp = steps_experiment(dir.path(), "steps", 4.0);
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    let (st, err) = Run::start(&os(&run_args(&exp, &a, "max", &[]))).finish();
    assert!(st.success(), "{err}");
    let mut run = Run::start(&os(&run_args(&exp, &b, "max", &["--live", "127.0.0.1:0"])));
    let mut stalled = Viewer::connect(run.live_addr());
    let all: Vec<String> = stalled.channels.keys().cloned().collect();
    stalled.subscribe(&all.iter().map(String::as_str).collect::<Vec<_>>());
    let (st, err) = run.finish();
    assert!(st.success(), "{err}");
    let (ra, rb) = (recording::Recording::open(&a).unwrap(), recording::Recording::open(&b).unwrap());
    for (x, y) in [(&ra.sensors, &rb.sensors), (&ra.command, &rb.command), (&ra.controller, &rb.controller)] {
        assert_eq!(x.len(), y.len(), "{}", x.topic());
        for name in x.names().map(String::from).collect::<Vec<_>>() {
            assert_eq!(x.f64(&name), y.f64(&name), "{} {name}: equal sample for sample", x.topic());
        }
    }
    assert_eq!(ra.events.len(), rb.events.len());
}

#[test]
fn a_port_alone_listens_on_loopback_and_a_bad_address_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let exp = steps_experiment(dir.path(), "steps", 2.6);
    // A port alone: loopback.
    let mut run = Run::start(&os(&run_args(&exp, &dir.path().join("a.mcap"), "realtime", &["--live", "0"])));
    let addr = run.live_addr();
    assert!(addr.ip().is_loopback() && addr.is_ipv4(), "bound {addr}");
    assert_ne!(addr.port(), 0);
    let v = Viewer::connect(addr);
    assert_eq!(v.info["capabilities"], json!([]), "no capability: read-only");
    // Whatever else a viewer asks is refused, and the run goes on.
    let mut v = v;
    v.send(
        json!({"op": "advertise", "channels": [{"id": 1, "topic": "/valves", "encoding": "json", "schemaName": "x"}]}),
    );
    v.send(json!({"op": "setParameters", "parameters": [{"name": "V_PA", "value": 1}]}));
    let mut refusals = 0;
    while refusals < 2 {
        let m = v.next_text();
        if m["op"] == "status" {
            assert_eq!(m["level"], 2, "{m}");
            assert!(m["message"].as_str().unwrap().contains("read-only"), "{m}");
            refusals += 1;
        }
    }
    let (st, err) = run.finish();
    assert!(st.success(), "{err}");
    assert!(!err.contains("beyond this machine"), "no warning for loopback: {err}");

    // Bad input: exit 2, naming the flag and the address; no recording is created.
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy_addr = busy.local_addr().unwrap().to_string();
    for (given, says) in [
        ("nonsense", "--live nonsense: no port"),
        ("127.0.0.1:99999", "--live 127.0.0.1:99999:"),
        (busy_addr.as_str(), &format!("--live {busy_addr}: cannot listen there") as &str),
    ] {
        let out = dir.path().join("bad.mcap");
        let o = daq().arg("run").args(run_args(&exp, &out, "max", &["--live", given])).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{given}: {err}");
        assert!(err.contains(says), "{given}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists() && !recording::active_path(&out).exists(), "no recording for bad input");
    }
}

/// `daq status --socket S --json`.
fn status(socket: &Path) -> Value {
    let o = daq().arg("status").arg("--socket").arg(socket).output().unwrap();
    serde_json::from_slice(&o.stdout).unwrap_or(Value::Null)
}

fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(start.elapsed() < Duration::from_secs(60), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_viewer_stays_connected_across_the_runs_of_the_daemon() {
    let dir = tempfile::tempdir().unwrap();
    let exp = steps_experiment(dir.path(), "steps", 2.6);
    let socket = dir.path().join("daq.sock");
    let mut serve = Process::new(env!("CARGO_BIN_EXE_daq"))
        .arg("serve")
        .arg("--rig")
        .arg(ufsc())
        .arg("--socket")
        .arg(&socket)
        .arg("--runs")
        .arg(dir.path())
        .args(["--live", "127.0.0.1:0"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    struct Kill(Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut err = BufReader::new(serve.stderr.take().unwrap());
    let serve = Kill(serve);
    let addr: SocketAddr = loop {
        let mut l = String::new();
        assert!(err.read_line(&mut l).unwrap() > 0, "daq serve ended before listening");
        if let Some(a) = l.split("live view on ws://").nth(1).and_then(|r| r.split_whitespace().next()) {
            break a.parse().unwrap();
        }
    };
    std::thread::spawn(move || std::io::copy(&mut err, &mut std::io::sink()));
    wait_for("the daemon's socket", || status(&socket)["ok"] == true);
    let mut v = Viewer::connect(addr);
    v.subscribe(&["/bench/events"]);
    wait_for("the viewer counted", || status(&socket)["live"]["clients"] == 1);
    let viewer = std::thread::spawn(move || read_all(v));
    for (i, speed) in ["realtime", "max"].into_iter().enumerate() {
        let out = dir.path().join(format!("run{i}.mcap"));
        let o = daq()
            .arg("start")
            .arg("--socket")
            .arg(&socket)
            .arg("--experiment")
            .arg(&exp)
            .arg("--out")
            .arg(&out)
            .args(["--speed", speed])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        if speed == "realtime" {
            // A technician on SSH: `daq status --follow`, one line a second.
            let mut follow = Process::new(env!("CARGO_BIN_EXE_daq"))
                .args(["status", "--follow", "--socket"])
                .arg(&socket)
                .stdout(Stdio::piped())
                .spawn()
                .unwrap();
            let mut lines = BufReader::new(follow.stdout.take().unwrap()).lines();
            let first = lines.next().unwrap().unwrap();
            let second = lines.next().unwrap().unwrap();
            let _ = follow.kill();
            let _ = follow.wait();
            let line = if first.starts_with("t ") { &first } else { &second };
            for part in [" x ", " x_ref ", " mode ", " p_max ", " trips 0", " dropped 0", "live 1 viewer(s)"] {
                assert!(line.contains(part), "{part:?} in {line:?}");
            }
            let s = status(&socket);
            assert!(s["now"]["x"].as_f64().is_some() && s["now"]["p_max_channel"].is_string(), "{s}");
        }
        wait_for("the run to end", || status(&socket)["state"] == "idle");
    }
    let s = status(&socket);
    assert_eq!(s["runs"], 2);
    assert_eq!(s["live"]["clients"], 1, "the viewer is still connected: {s}");
    drop(serve);
    let r = viewer.join().unwrap();
    let events = &r.by_sub[&0];
    let count = |kind: &str| events.iter().filter(|e| e["kind"] == kind).count();
    assert_eq!((count("run_start"), count("run_end")), (2, 2), "both runs' events: {events:?}");
}

#[test]
fn the_layout_plots_only_fields_the_live_view_carries() {
    let path = common::workspace_root().join("docs/live-layout.json");
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let reserved = [
        "p_A", "p_B", "p_C", "p_D", "p_1", "p_2", "p_3", "p_S", "p_T", "p_L1", "p_L2", "x", "F_L", "q_m", "p_v1",
        "p_v2", "n_p",
    ];
    let fields = |topic: recording::Topic| -> Vec<String> {
        let doc: Value = serde_json::from_str(&recording::schema_document(topic, &[])).unwrap();
        let mut f: Vec<String> = doc["properties"].as_object().unwrap().keys().cloned().collect();
        if topic == recording::Topic::Sensors {
            f.extend(reserved.iter().map(|s| s.to_string()));
        }
        f
    };
    let panels = layout["configById"].as_object().unwrap();
    let mut checked = 0;
    for (id, cfg) in panels {
        let paths: Vec<String> = match cfg.get("paths") {
            Some(p) => p.as_array().unwrap().iter().map(|p| p["value"].as_str().unwrap().to_string()).collect(),
            None => vec![cfg["topicPath"].as_str().unwrap().to_string()],
        };
        for p in paths {
            let (topic, field) = p.split_once('.').map_or((p.as_str(), None), |(t, f)| (t, Some(f)));
            let t = recording::Topic::from_name(topic).unwrap_or_else(|| panic!("{id}: {topic} is no topic"));
            if let Some(f) = field {
                assert!(fields(t).iter().any(|x| x == f), "{id}: {topic} has no field {f}");
            }
            checked += 1;
        }
    }
    assert!(checked > 20, "{checked} paths");
    // Every panel is placed in the layout tree.
    let tree = layout["layout"].to_string();
    for id in panels.keys() {
        assert!(tree.contains(&format!("\"{id}\"")), "{id} placed");
    }
}
