//! `daq serve` and its clients `daq start|stop|abort|status`.
//!
//! ```text
//! daq serve --rig R.toml --socket PATH [--runs DIR]
//! daq start --socket PATH --experiment E.toml --out F.mcap [--seed N] [--speed realtime|max] [--virtual-rig V]
//! daq stop|abort|status --socket PATH [--json]
//! ```
//!
//! The daemon listens on a Unix stream socket readable and writable by its owner and
//! group only (mode 0660): the socket's permissions are the access control. One JSON
//! object per line each way: requests `{"cmd":"start","experiment":..,"out":..,
//! "seed":..,"speed":..,"virtual_rig":..}`, `{"cmd":"stop"}`, `{"cmd":"abort"}`,
//! `{"cmd":"status"}`; replies `{"ok":true,..}` or `{"ok":false,"error":".."}`. One run
//! at a time: a `start` while a run is in progress is refused, whoever sends it. At
//! start-up the daemon recovers every `*.mcap.active` left in `--runs` by a crash.
//! SIGINT/SIGTERM stop a run in progress cleanly (safe state, file closed), then the
//! daemon exits and removes its socket.

use crate::cmd_run;
use crate::Failure;
use clap::Args;
use clap::ValueEnum;
use daq::runner::Speed;
use daq::runner::{Request, RunControl};
use daq::session::{self, BackendChoice, RunSpec};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt};

/// Arguments of `daq serve`.
#[derive(Args, Debug)]
pub struct ServeArgs {
    /// The rig file (TOML).
    #[arg(long)]
    pub rig: PathBuf,
    /// The control socket to create.
    #[arg(long)]
    pub socket: PathBuf,
    /// Directory scanned at start-up for recordings cut short by a crash
    /// (`*.mcap.active`), created if missing; default: the current directory.
    #[arg(long, default_value = ".")]
    pub runs: PathBuf,
    /// Stream every run live to Foxglove/Lichtblick (Foxglove WebSocket, read-only) on
    /// ADDR: HOST:PORT, or a port alone for loopback; `--live` alone is 127.0.0.1:8765.
    /// Viewers stay connected across runs.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = daq::live::DEFAULT_ADDR)]
    pub live: Option<String>,
}

/// Arguments of `daq start`.
#[derive(Args, Debug)]
pub struct StartArgs {
    /// The daemon's control socket.
    #[arg(long)]
    pub socket: PathBuf,
    /// The experiment file (TOML), as the daemon sees it.
    #[arg(long)]
    pub experiment: PathBuf,
    /// The recording to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the virtual rig's noise (sim backend).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Pacing.
    #[arg(long, value_enum, default_value_t = Speed::Realtime)]
    pub speed: Speed,
    /// Virtual rig for the sim backend (default: the rig's `virtual_twin`).
    #[arg(long)]
    pub virtual_rig: Option<PathBuf>,
}

/// Arguments of `daq stop|abort|status`.
#[derive(Args, Debug)]
pub struct ClientArgs {
    /// The daemon's control socket.
    #[arg(long)]
    pub socket: PathBuf,
    /// Print the daemon's reply as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `daq status`.
#[derive(Args, Debug)]
pub struct StatusArgs {
    /// The daemon's control socket.
    #[arg(long)]
    pub socket: PathBuf,
    /// Print the daemon's reply as JSON on stdout (the default).
    #[arg(long)]
    pub json: bool,
    /// Print a one-line summary once per second (position, reference, chamber mode,
    /// highest pressure, trips, dropped samples) until interrupted.
    #[arg(long)]
    pub follow: bool,
}

/// The daemon's state, shared between connections and the run thread.
#[derive(Default)]
struct State {
    /// The live view (`--live`), serving every run.
    live: Option<Arc<daq::live::LiveServer>>,
    /// The run in progress.
    active: Option<Active>,
    /// Summary of the last finished run.
    last: Option<Value>,
    /// Runs finished since start-up.
    runs: u64,
}

struct Active {
    control: Arc<RunControl>,
    experiment: String,
    out: PathBuf,
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Run `daq serve`.
pub fn serve(args: ServeArgs) -> Result<(), Failure> {
    // The rig is checked once, now: a bad rig file is an error at start-up.
    config::rigfile::load(&args.rig).map_err(|e| Failure::input(e.to_string()))?;
    if !args.runs.is_dir() {
        std::fs::create_dir_all(&args.runs).map_err(|e| {
            Failure::input(format!("--runs {}: cannot create the runs folder: {e}", args.runs.display()))
        })?;
        eprintln!("daq serve: created the runs folder {}", args.runs.display());
    }
    match recording::recover_leftovers(&args.runs) {
        Ok(results) => {
            for r in results {
                match r {
                    Ok(rep) => eprintln!("daq serve: recovered {} ({} messages)", rep.output.display(), rep.messages),
                    Err(e) => eprintln!("daq serve: could not recover a leftover recording: {e}"),
                }
            }
        }
        Err(e) => return Err(Failure::input(format!("--runs {}: {e}", args.runs.display()))),
    }
    if args.socket.exists() {
        if UnixStream::connect(&args.socket).is_ok() {
            return Err(Failure::input(format!(
                "{}: a daemon is already listening on this socket (use `daq status --socket {}`)",
                args.socket.display(),
                args.socket.display()
            )));
        }
        std::fs::remove_file(&args.socket)
            .map_err(|e| Failure::input(format!("{}: stale socket, cannot remove it: {e}", args.socket.display())))?;
    }
    let live = args.live.as_deref().map(|a| cmd_run::start_live(a, "daq serve")).transpose()?.map(Arc::new);
    let signalled = cmd_run::signal_flag()?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .enable_time()
        .build()
        .map_err(|e| Failure::failed(format!("cannot start the runtime: {e}")))?;
    let rig = absolute(&args.rig);
    let result = rt.block_on(listen(&args.socket, rig, Arc::clone(&signalled), live));
    let _ = std::fs::remove_file(&args.socket);
    result
}

async fn listen(
    socket: &Path,
    rig: PathBuf,
    signalled: Arc<AtomicBool>,
    live: Option<Arc<daq::live::LiveServer>>,
) -> Result<(), Failure> {
    let listener = tokio::net::UnixListener::bind(socket)
        .map_err(|e| Failure::input(format!("{}: cannot create the control socket: {e}", socket.display())))?;
    std::fs::set_permissions(socket, std::fs::Permissions::from_mode(0o660)).map_err(|e| {
        Failure::failed(format!("{}: cannot restrict the socket to owner and group: {e}", socket.display()))
    })?;
    eprintln!("daq serve: listening on {} (owner and group only), rig {}", socket.display(), rig.display());
    let state = Arc::new(Mutex::new(State { live, ..State::default() }));
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    loop {
        tokio::select! {
            accepted = listener.accept() => {
                if let Ok((stream, _)) = accepted {
                    let (state, rig, signalled) = (Arc::clone(&state), rig.clone(), Arc::clone(&signalled));
                    tokio::spawn(async move { connection(stream, state, rig, signalled).await });
                }
            }
            _ = tick.tick() => {
                if signalled.load(Ordering::Relaxed) {
                    let active = lock(&state).active.as_ref().map(|a| Arc::clone(&a.control));
                    match active {
                        Some(c) => c.request(Request::Signal),
                        None => {
                            eprintln!("daq serve: signal received, exiting");
                            return Ok(());
                        }
                    }
                }
            }
        }
    }
}

fn lock(state: &Mutex<State>) -> std::sync::MutexGuard<'_, State> {
    // A panicking run thread must not take the daemon down with it.
    state.lock().unwrap_or_else(|p| p.into_inner())
}

async fn connection(
    stream: tokio::net::UnixStream,
    state: Arc<Mutex<State>>,
    rig: PathBuf,
    signalled: Arc<AtomicBool>,
) {
    let (read, mut write) = stream.into_split();
    let mut lines = tokio::io::BufReader::new(read).lines();
    while let Ok(Some(line)) = lines.next_line().await {
        let reply = match serde_json::from_str::<Value>(&line) {
            Ok(req) => handle(&req, &state, &rig, &signalled),
            Err(e) => json!({"ok": false, "error": format!("not a JSON request: {e}")}),
        };
        let mut text = reply.to_string();
        text.push('\n');
        if write.write_all(text.as_bytes()).await.is_err() {
            return;
        }
    }
}

fn handle(req: &Value, state: &Arc<Mutex<State>>, rig: &Path, signalled: &Arc<AtomicBool>) -> Value {
    let cmd = req.get("cmd").and_then(Value::as_str).unwrap_or("");
    match cmd {
        "status" => {
            let s = lock(state);
            let mut v =
                json!({"ok": true, "state": if s.active.is_some() { "running" } else { "idle" }, "runs": s.runs});
            if let Some(a) = &s.active {
                v["experiment"] = json!(a.experiment);
                v["out"] = json!(a.out.display().to_string());
                v["ticks"] = json!(a.control.ticks.load(Ordering::Relaxed));
                v["planned"] = json!(a.control.planned.load(Ordering::Relaxed));
                if let Some(h) = a.control.health.read() {
                    v["health"] = json!({
                        "t": h.t,
                        "period_p50_us": h.period_p50_us,
                        "period_p99_us": h.period_p99_us,
                        "period_max_us": h.period_max_us,
                        "overruns": h.overruns,
                        "dropped": h.dropped,
                        "live_clients": h.live_clients,
                        "live_dropped": h.live_dropped,
                        "cost": h.cost.as_ref().map(daq::tick_cost::to_json),
                    });
                }
                if let Some(n) = a.control.now.read() {
                    let channel = |i: usize| a.control.channels.get().and_then(|c| c.get(i)).cloned();
                    v["now"] = json!({
                        "t": n.t,
                        "x": n.x,
                        "x_ref": n.x_ref,
                        "chamber_mode": n.chamber_mode.map(|m| m.name()),
                        "p_max": n.p_max.map(|p| p.0),
                        "p_max_channel": n.p_max.and_then(|p| channel(p.1)),
                        "trips": n.trips,
                    });
                }
            }
            if let Some(l) = &s.live {
                v["live"] = json!({
                    "addr": l.local_addr().to_string(),
                    "clients": l.stats().clients(),
                    "dropped": l.stats().dropped(),
                });
            }
            if let Some(l) = &s.last {
                v["last"] = l.clone();
            }
            v
        }
        "stop" | "abort" => {
            let s = lock(state);
            match &s.active {
                Some(a) => {
                    a.control.request(if cmd == "stop" { Request::Stop } else { Request::Abort });
                    json!({"ok": true, "state": "stopping", "out": a.out.display().to_string()})
                }
                None => json!({"ok": false, "error": "no run in progress"}),
            }
        }
        "start" => start(req, state, rig, signalled),
        other => {
            json!({"ok": false, "error": format!("unknown command {other:?}; expected start, stop, abort or status")})
        }
    }
}

fn start(req: &Value, state: &Arc<Mutex<State>>, rig: &Path, signalled: &Arc<AtomicBool>) -> Value {
    let text = |k: &str| req.get(k).and_then(Value::as_str).map(PathBuf::from);
    let (Some(experiment), Some(out)) = (text("experiment"), text("out")) else {
        return json!({"ok": false, "error": "start needs \"experiment\" and \"out\""});
    };
    let s = req.get("speed").and_then(Value::as_str).unwrap_or("realtime");
    let Ok(speed) = Speed::from_str(s, false) else {
        return json!({"ok": false, "error": format!("speed {s:?}: expected \"realtime\" or \"max\"")});
    };
    let spec = RunSpec {
        rig: rig.to_path_buf(),
        experiment,
        backend: BackendChoice::Sim {
            virtual_rig: text("virtual_rig"),
            seed: req.get("seed").and_then(Value::as_u64).unwrap_or(0),
        },
        out: out.clone(),
        speed,
        pressure_limit: None,
    };
    let mut s = lock(state);
    if let Some(a) = &s.active {
        return json!({"ok": false, "error": format!(
            "a run is already in progress ({} -> {}); stop it first",
            a.experiment,
            a.out.display()
        )});
    }
    // Prepared under the lock, so two clients cannot both pass the check.
    let prepared = match session::prepare_live(&spec, s.live.as_deref()) {
        Ok(p) => p,
        Err(e) => {
            let f = Failure::from(e);
            return json!({"ok": false, "error": f.message, "code": f.code});
        }
    };
    let control = Arc::new(RunControl::default());
    let experiment = spec.experiment.display().to_string();
    s.active = Some(Active { control: Arc::clone(&control), experiment: experiment.clone(), out: out.clone() });
    drop(s);
    let (state, signalled) = (Arc::clone(state), Arc::clone(signalled));
    std::thread::spawn(move || {
        let result = session::execute(prepared, &control, &signalled, |_| {});
        let last = match result {
            Ok(summary) => {
                eprintln!("daq run: {summary}");
                json!({
                    "experiment": experiment,
                    "out": summary.out.display().to_string(),
                    "samples": summary.report.samples,
                    "trips": summary.report.trips.iter().map(|t| t.name.clone()).collect::<Vec<_>>(),
                    "period_p99_us": summary.report.period_p99_us,
                    "period_max_us": summary.report.period_max_us,
                    "overruns": summary.report.overruns,
                    "cost": daq::tick_cost::to_json(&summary.report.cost),
                    "error": summary.recording_error,
                })
            }
            Err(e) => json!({"experiment": experiment, "error": e.to_string()}),
        };
        let mut s = lock(&state);
        s.active = None;
        s.last = Some(last);
        s.runs += 1;
    });
    json!({"ok": true, "state": "running", "out": out.display().to_string()})
}

/// Sends one request and returns the reply.
fn request(socket: &Path, req: &Value) -> Result<Value, Failure> {
    let mut stream = UnixStream::connect(socket).map_err(|e| {
        Failure::input(format!(
            "{}: cannot connect to the daemon ({e}); is `daq serve --socket {}` running, and are you in its group?",
            socket.display(),
            socket.display()
        ))
    })?;
    let mut line = req.to_string();
    line.push('\n');
    stream.write_all(line.as_bytes()).map_err(|e| Failure::failed(format!("{}: {e}", socket.display())))?;
    let mut reply = String::new();
    BufReader::new(&stream)
        .read_line(&mut reply)
        .map_err(|e| Failure::failed(format!("{}: no reply: {e}", socket.display())))?;
    serde_json::from_str(&reply).map_err(|e| Failure::failed(format!("{}: bad reply {reply:?}: {e}", socket.display())))
}

fn report(reply: Value, json_out: bool) -> Result<(), Failure> {
    if json_out {
        crate::stdout(&format!("{reply}\n"));
    }
    if reply.get("ok").and_then(Value::as_bool) == Some(true) {
        if !json_out {
            eprintln!("daq: {reply}");
        }
        Ok(())
    } else {
        let msg = reply.get("error").and_then(Value::as_str).unwrap_or("request refused").to_string();
        let code = reply.get("code").and_then(Value::as_u64).unwrap_or(1) as u8;
        Err(Failure { code, message: msg })
    }
}

/// Run `daq start`.
pub fn start_client(args: StartArgs) -> Result<(), Failure> {
    let speed = args.speed.as_str();
    let mut req = json!({
        "cmd": "start",
        "experiment": absolute(&args.experiment).display().to_string(),
        "out": absolute(&args.out).display().to_string(),
        "seed": args.seed,
        "speed": speed,
    });
    if let Some(v) = &args.virtual_rig {
        req["virtual_rig"] = json!(absolute(v).display().to_string());
    }
    report(request(&args.socket, &req)?, false)
}

/// Run `daq stop` or `daq abort` (`cmd`).
pub fn client(cmd: &str, args: ClientArgs) -> Result<(), Failure> {
    report(request(&args.socket, &json!({ "cmd": cmd }))?, args.json)
}

/// Run `daq status`: the daemon's reply as JSON, or with `--follow` one line per second.
pub fn status(args: StatusArgs) -> Result<(), Failure> {
    if !args.follow {
        return report(request(&args.socket, &json!({"cmd": "status"}))?, true);
    }
    loop {
        let reply = request(&args.socket, &json!({"cmd": "status"}))?;
        crate::stdout(&format!("{}\n", follow_line(&reply)));
        std::thread::sleep(Duration::from_secs(1));
    }
}

/// One line of `daq status --follow`: x, x_ref, chamber mode, the highest pressure,
/// trips and dropped samples of the run in progress (or the daemon idle), then the
/// live view's viewers and drops.
pub fn follow_line(s: &Value) -> String {
    let mm = |v: &Value| v.as_f64().map_or("-".to_string(), |x| format!("{:.1} mm", x * 1e3));
    let mut line = if s["state"] == "running" {
        let n = &s["now"];
        let p = match (n["p_max"].as_f64(), n["p_max_channel"].as_str()) {
            (Some(p), Some(c)) => format!("{:.1} bar ({c})", p / 1e5),
            _ => "-".to_string(),
        };
        format!(
            "t {:.1} s  x {}  x_ref {}  mode {}  p_max {}  trips {}  dropped {}",
            n["t"].as_f64().unwrap_or(0.0),
            mm(&n["x"]),
            mm(&n["x_ref"]),
            n["chamber_mode"].as_str().unwrap_or("-"),
            p,
            n["trips"].as_u64().unwrap_or(0),
            s["health"]["dropped"].as_u64().unwrap_or(0),
        )
    } else {
        format!("idle, {} run(s) done", s["runs"].as_u64().unwrap_or(0))
    };
    if let Some(l) = s.get("live") {
        line.push_str(&format!(
            "  live {} viewer(s), {} dropped",
            l["clients"].as_u64().unwrap_or(0),
            l["dropped"].as_u64().unwrap_or(0)
        ));
    }
    line
}
