//! Benchmark: what the live view (`--live`, issue 16) costs the daemon, as CPU time
//! against the same run without it, in one process.
//!
//! Runs the daemon's `--speed realtime` session in this process three times — without
//! the live view, with it and one viewer, without it again — on the documented rig
//! `rigs/ufsc-deha.toml` and its virtual twin, seed 1, a closed-loop position
//! experiment of `--seconds N` (default 10) with steps and a load change generated into
//! a temporary directory. The viewer is another process (this benchmark re-run as
//! `--viewer ADDR`), a plain WebSocket client speaking `foxglove.websocket.v1` that
//! subscribes to every channel at the default 100 Hz (and with `--full-rate` to the
//! 1 kHz twins too), so the CPU counted here (`getrusage(RUSAGE_SELF)`: every thread
//! of the daemon — loop, recording writer, live server) is the daemon's alone.
//!
//! Printed: the CPU time of each run, the extra CPU of the live run over the mean of
//! the two without as a share of one core (extra CPU seconds / wall seconds), the
//! ratio of the CPU times, the messages the viewer received, and whether the target
//! (≤ 5 % of one core) was met. Reported, never enforced.
//!
//! ```text
//! cargo bench -p daq --bench live_cost [-- --seconds N] [--full-rate]
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use daq::live::LiveServer;
use daq::runner::{RunControl, Speed};
use daq::session::{self, BackendChoice, RunSpec};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::process::{Command, ExitCode, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

/// The target: extra CPU of streaming to one viewer, share of one core.
const TARGET: f64 = 0.05;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(i) = args.iter().position(|a| a == "--viewer") {
        return viewer(&args[i + 1], args.iter().any(|a| a == "--full-rate"));
    }
    let seconds = args
        .iter()
        .position(|a| a == "--seconds")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse::<f64>().ok())
        .unwrap_or(10.0);
    let full = args.iter().any(|a| a == "--full-rate");
    match run(seconds, full) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("live_cost: {e}");
            ExitCode::FAILURE
        }
    }
}

/// CPU time of this process so far (user + system, every thread) [s].
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(u.ru_utime) + tv(u.ru_stime)
}

/// One realtime run; with `live`, streamed. (CPU s, wall s).
fn one_run(spec: &RunSpec, live: Option<&LiveServer>) -> Result<(f64, f64), String> {
    let _ = std::fs::remove_file(&spec.out);
    let prepared = session::prepare_live(spec, live).map_err(|e| e.to_string())?;
    let (c0, w0) = (cpu_seconds(), Instant::now());
    let s = session::execute(prepared, &Arc::new(RunControl::default()), &AtomicBool::new(false), |_| {})
        .map_err(|e| e.to_string())?;
    let (cpu, wall) = (cpu_seconds() - c0, w0.elapsed().as_secs_f64());
    eprintln!("  {s}");
    Ok((cpu, wall))
}

fn run(seconds: f64, full: bool) -> Result<(), String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let spec = RunSpec {
        rig: root.join("rigs/ufsc-deha.toml"),
        experiment: common::steps_experiment(dir.path(), "live-cost", seconds),
        backend: BackendChoice::Sim { virtual_rig: None, seed: 1 },
        out: dir.path().join("run.mcap"),
        speed: Speed::Realtime,
        pressure_limit: None,
    };
    println!("live_cost: {seconds} s realtime runs, viewer at {}", if full { "full rate (1 kHz)" } else { "100 Hz" });
    let (base1, wall1) = one_run(&spec, None)?;
    let server = LiveServer::start("127.0.0.1:0".parse().map_err(|e| format!("{e}"))?).map_err(|e| e.to_string())?;
    let addr = server.local_addr();
    let mut cmd = Command::new(std::env::current_exe().map_err(|e| e.to_string())?);
    cmd.args(["--viewer", &addr.to_string()]);
    if full {
        cmd.arg("--full-rate");
    }
    let mut child = cmd.stdin(Stdio::null()).spawn().map_err(|e| format!("the viewer: {e}"))?;
    let t = Instant::now();
    while server.stats().clients() < 1 {
        if t.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            return Err("the viewer never connected".into());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let c0 = cpu_seconds();
    let (live, wall_live) = one_run(&spec, Some(&server))?;
    let stats = Arc::clone(server.stats());
    server.shutdown(Duration::from_secs(2));
    let after = cpu_seconds() - c0 - live;
    let _ = child.wait();
    let (base2, wall2) = one_run(&spec, None)?;
    let base = (base1 + base2) / 2.0;
    let extra = (live - base) / wall_live;
    println!("CPU without --live: {base1:.3} s / {base2:.3} s (wall {wall1:.2} s / {wall2:.2} s)");
    println!("CPU with --live and one viewer: {live:.3} s (wall {wall_live:.2} s; + {after:.3} s to close the stream)");
    println!(
        "extra CPU: {:.2} % of one core; ratio with/without {:.3}; {} message(s) dropped",
        extra * 100.0,
        live / base,
        stats.dropped()
    );
    println!("target ≤ {:.0} % of one core: {}", TARGET * 100.0, if extra <= TARGET { "met" } else { "NOT met" });
    Ok(())
}

/// The viewer process: subscribes and reads until the server closes.
fn viewer(addr: &str, full: bool) -> ExitCode {
    let Ok(addr) = addr.parse::<SocketAddr>() else { return ExitCode::from(2) };
    let Ok(stream) = TcpStream::connect(addr) else { return ExitCode::FAILURE };
    let Ok(mut req) = format!("ws://{addr}/").into_client_request() else { return ExitCode::FAILURE };
    if let Ok(v) = "foxglove.websocket.v1".parse() {
        req.headers_mut().insert("Sec-WebSocket-Protocol", v);
    }
    let Ok((mut ws, _)) = tungstenite::client::client(req, stream) else { return ExitCode::FAILURE };
    let mut subscribed = std::collections::HashSet::new();
    let (mut messages, mut bytes) = (0u64, 0u64);
    let mut next = 0u64;
    loop {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let Ok(m) = serde_json::from_str::<serde_json::Value>(t.as_str()) else { continue };
                if m["op"] != "advertise" {
                    continue;
                }
                let mut subs = Vec::new();
                for c in m["channels"].as_array().into_iter().flatten() {
                    let topic = c["topic"].as_str().unwrap_or("");
                    let id = c["id"].as_u64().unwrap_or(0);
                    if (full || !topic.ends_with(daq::live::FULL_RATE_SUFFIX)) && subscribed.insert(id) {
                        subs.push(serde_json::json!({"id": next, "channelId": id}));
                        next += 1;
                    }
                }
                let req = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                if ws.send(Message::text(req.to_string())).is_err() {
                    break;
                }
            }
            Ok(Message::Binary(b)) => {
                messages += 1;
                bytes += b.len() as u64;
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    eprintln!("  viewer: {messages} message(s), {:.1} MB", bytes as f64 / 1e6);
    ExitCode::SUCCESS
}
