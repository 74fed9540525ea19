//! The tick allocates (and frees) nothing: a run of the daemon (session, loop thread, sim backend,
//! position controller, recording hand-off) under a counting allocator, counted on the
//! loop thread from the second second of the run on.
//!
//! Its own binary: the global allocator counts only on threads that switched it on
//! (the loop thread, from tick 1000), so the test harness and the writer thread are
//! not counted.

use daq::backend::sim::SimBackend;
use daq::backend::{Apparatus, Backend, BackendError, Capabilities, Configuration, Health, Plant, Scan};
use daq::runner::{RunControl, Speed};
use daq::session::{self, BackendChoice, RunSpec};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

thread_local! {
    /// Whether this thread counts (the loop thread, once it reaches [`FROM_TICK`]).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    /// Allocations, reallocations and frees of this thread while counting.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

struct Counting;

fn count() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    }
}

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: every call is forwarded to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // A free takes the allocator's locks too.
        count();
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Tick from which allocations count: the first second is the loop's warm-up (the
/// recording's first chunk, the solver's first steps).
const FROM_TICK: u64 = 1000;

/// What the counting backend saw: allocations per tick (tick, count), the first few.
#[derive(Default)]
struct Seen {
    ticks_counted: u64,
    allocating: Vec<(u64, u64)>,
}

/// The sim backend, switching the count on for the loop thread at tick
/// [`FROM_TICK`] and attributing the allocations between two scans to the tick
/// before.
struct CountingPlant {
    sim: SimBackend,
    last: u64,
    seen: Arc<Mutex<Seen>>,
    /// The program stage allocates too (the test that the count can fail).
    allocate_in_tick: bool,
}

impl Backend for CountingPlant {
    fn capabilities(&self) -> &Capabilities {
        self.sim.capabilities()
    }
    fn read_scan(&mut self, scan: &mut Scan) -> Result<(), BackendError> {
        let now = allocations();
        if scan.index >= FROM_TICK && COUNTING.with(Cell::get) {
            let n = now - self.last;
            let mut seen = self.seen.lock().unwrap();
            seen.ticks_counted += 1;
            if n > 0 && seen.allocating.len() < seen.allocating.capacity() {
                seen.allocating.push((scan.index, n));
            }
        }
        self.sim.read_scan(scan)?;
        if scan.index == FROM_TICK {
            COUNTING.with(|c| c.set(true));
        }
        self.last = allocations();
        Ok(())
    }
    fn write_command(&mut self, cmd: &[bool; 11], at: f64) -> Result<f64, BackendError> {
        if self.allocate_in_tick {
            // As a stage that formats a string per tick would.
            std::hint::black_box(format!("{at}"));
        }
        self.sim.write_command(cmd, at)
    }
    fn health(&self) -> Health {
        self.sim.health()
    }
}

impl Plant for CountingPlant {
    fn configure(&mut self, c: Configuration) -> Result<(), BackendError> {
        Plant::configure(&mut self.sim, c)
    }
    fn set_apparatus(&mut self, a: &Apparatus) {
        Plant::set_apparatus(&mut self.sim, a)
    }
}

/// A viewer of the live view subscribed to every channel, full rate included, reading
/// until the server closes.
fn viewer(addr: std::net::SocketAddr) -> std::thread::JoinHandle<u64> {
    use tungstenite::client::IntoClientRequest;
    let stream = std::net::TcpStream::connect(addr).unwrap();
    let mut req = format!("ws://{addr}/").into_client_request().unwrap();
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.websocket.v1".parse().unwrap());
    let (mut ws, _) = tungstenite::client::client(req, stream).unwrap();
    std::thread::spawn(move || {
        let (mut messages, mut next) = (0u64, 0u64);
        loop {
            match ws.read() {
                Ok(tungstenite::Message::Text(t)) => {
                    let m: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
                    if m["op"] == "advertise" {
                        let subs: Vec<serde_json::Value> = m["channels"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|c| {
                                next += 1;
                                serde_json::json!({"id": next, "channelId": c["id"]})
                            })
                            .collect();
                        let req = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                        let _ = ws.send(tungstenite::Message::text(req.to_string()));
                    }
                }
                Ok(tungstenite::Message::Binary(_)) => messages += 1,
                Ok(_) => {}
                Err(_) => return messages,
            }
        }
    })
}

/// A closed-loop position run with steps, a ramp and load changes (valves switching,
/// the controller's every branch), 4 s at `--speed max`; returns what was counted.
fn counted_run(allocate_in_tick: bool) -> Seen {
    counted_run_live(allocate_in_tick, false)
}

/// [`counted_run`], streamed by the live view to a viewer when `live`.
fn counted_run_live(allocate_in_tick: bool, live: bool) -> Seen {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let experiment = dir.path().join("steps.toml");
    std::fs::write(
        &experiment,
        "kind = \"position\"\nname = \"steps\"\nduration = \"4 s\"\ntank_pressure = \"10 bar\"\n\
         [initial]\nx = \"50 mm\"\n\
         [[reference]]\nhold = { duration = \"0.5 s\" }\n[[reference]]\nstep = { to = \"100 mm\" }\n\
         [[reference]]\nhold = { duration = \"1 s\" }\n[[reference]]\nramp = { to = \"60 mm\", duration = \"1 s\" }\n\
         [[reference]]\nhold = { duration = \"1.5 s\" }\n\
         [[load]]\nhold = { duration = \"1.8 s\" }\n[[load]]\nstep = { to = \"5 kN\" }\n\
         [[load]]\nhold = { duration = \"2.2 s\" }\n",
    )
    .unwrap();
    let spec = RunSpec {
        rig: root.join("rigs/ufsc-deha.toml"),
        experiment,
        backend: BackendChoice::Sim { virtual_rig: None, seed: 3 },
        out: dir.path().join("steps.mcap"),
        speed: Speed::Max,
        pressure_limit: None,
    };
    let seen = Arc::new(Mutex::new(Seen { ticks_counted: 0, allocating: Vec::with_capacity(16) }));
    let s = Arc::clone(&seen);
    let server = live.then(|| daq::live::LiveServer::start("127.0.0.1:0".parse().unwrap()).unwrap());
    let watching = server.as_ref().map(|l| viewer(l.local_addr()));
    let prepared = session::prepare_wrapped_live(
        &spec,
        &mut |sim| {
            Ok(Box::new(CountingPlant { sim, last: 0, seen: Arc::clone(&s), allocate_in_tick })
                as Box<dyn Plant + Send>)
        },
        server.as_ref(),
    )
    .unwrap();
    let summary =
        session::execute(prepared, &Arc::new(RunControl::default()), &AtomicBool::new(false), |_| {}).unwrap();
    if let (Some(l), Some(w)) = (server, watching) {
        l.shutdown(std::time::Duration::from_secs(2));
        assert!(w.join().unwrap() > 0, "the viewer received messages");
    }
    assert!(summary.report.trips.is_empty(), "{:?}", summary.report.trips);
    assert_eq!(summary.report.samples, 4000);
    let seen = std::mem::take(&mut *seen.lock().unwrap());
    seen
}

#[test]
fn the_tick_allocates_nothing_after_the_first_second() {
    let seen = counted_run(false);
    assert_eq!(seen.ticks_counted, 4000 - FROM_TICK - 1, "every tick from the second second on was counted");
    assert!(seen.allocating.is_empty(), "ticks that allocated (tick, allocations): {:?}", seen.allocating);
}

#[test]
fn the_tick_allocates_nothing_with_the_live_view_streaming_to_a_viewer() {
    let seen = counted_run_live(false, true);
    assert_eq!(seen.ticks_counted, 4000 - FROM_TICK - 1);
    assert!(seen.allocating.is_empty(), "ticks that allocated (tick, allocations): {:?}", seen.allocating);
}

#[test]
fn a_stage_that_allocates_is_caught() {
    let seen = counted_run(true);
    assert!(!seen.allocating.is_empty(), "an allocation per tick must be counted");
    assert_eq!(seen.allocating[0].0, FROM_TICK, "from the first counted tick on: {:?}", seen.allocating);
}
