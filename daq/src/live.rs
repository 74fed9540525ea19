//! The live view (`daq run|serve --live ADDR`): the recording's topics streamed over the
//! Foxglove WebSocket protocol (`foxglove.websocket.v1`), read-only, so Foxglove or
//! Lichtblick watches the bench while it records.
//!
//! # Channels
//!
//! Every topic of the recording is a channel of the same name, encoding `json`, with
//! the same schema name and JSON Schema document (`jsonschema`) as the recording's
//! channel, and the same payloads byte for byte: a viewer needs no set-up beyond the
//! address. The per-tick topics (`/bench/sensors`, `/bench/command`,
//! `/bench/controller`, `/bench/setpoint`) are decimated to [`DEFAULT_RATE_HZ`] (every
//! 10th sample of a 1 kHz bench: the samples whose `seq` is a multiple of 10); each
//! also has a full-rate twin, the topic name with [`FULL_RATE_SUFFIX`]
//! (`/bench/sensors/full_rate`), which a viewer subscribes to when it wants every sample.
//! Events, health and valve edges go out as they are written. The message time stamp
//! is the recording's `log_time` (run start + `t`).
//!
//! # The loop never waits for a viewer
//!
//! The loop does nothing for the live view: its messages reach the recording writer
//! through the writer's wait-free ring as always, and the writer thread hands each
//! written payload the live view wants (an [`recording::Observer`], [`Feed`]) to this
//! server's thread through a second bounded wait-free ring (`rtrb`). A full ring drops
//! the message, counted. The server thread (tokio, one thread) fans each message out
//! to the viewers subscribed to its channel, each through a bounded queue of its own
//! ([`CLIENT_QUEUE`] messages): a slow or stalled viewer fills its queue and loses
//! messages, counted, while the others, the writer and the loop go on. The count is the
//! `live_dropped` field of `/bench/health` and is shown by `daq status`.
//!
//! # Safe by default
//!
//! An address given as a port alone (`--live 8765`, or `:8765`) listens on loopback
//! (127.0.0.1); any other address is bound exactly as given (a non-loopback one with a
//! warning). The server announces no capability: it accepts `subscribe` and
//! `unsubscribe` only and answers anything else (client publishing, parameters,
//! services) with an error status, so nothing a viewer sends reaches the bench. At most
//! [`MAX_CLIENTS`] viewers at a time.
//!
//! # Across runs
//!
//! One server serves one `daq run`, or every run of a `daq serve` daemon: a viewer stays
//! connected between runs and sees each run's messages (a run whose sensor channels
//! differ from the previous one's re-advertises `/bench/sensors` under a new id).

use futures_util::{SinkExt, StreamExt};
use recording::{self as rec, Topic};
use serde_json::{json, Value};
use std::collections::{HashMap, VecDeque};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::Message as WsMessage;

/// The address the guide suggests: loopback, Foxglove's usual port.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// The WebSocket subprotocol spoken.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Rate of the decimated per-tick channels [Hz].
pub const DEFAULT_RATE_HZ: f64 = 100.0;
/// Suffix of the full-rate twin of a per-tick channel (`/bench/sensors/full_rate`).
pub const FULL_RATE_SUFFIX: &str = "/full_rate";
/// Viewers at a time; one more is refused with an error status.
pub const MAX_CLIENTS: usize = 16;
/// Messages waiting for one viewer before its newest are dropped: 2 s of the decimated
/// channels and the events, 0.5 s at full rate.
pub const CLIENT_QUEUE: usize = 2048;
/// Messages waiting between the recording writer and the server thread.
const FEED_QUEUE: usize = 16_384;
/// Kernel send buffer per viewer [bytes]: bounds what a stalled viewer holds.
const SEND_BUFFER: usize = 128 * 1024;
/// How often the server thread collects what the writer handed over.
const PUMP_INTERVAL: Duration = Duration::from_millis(5);

/// What the live view counts, shared with the loop (which puts it in `/bench/health`)
/// and `daq status` (lock-free).
#[derive(Debug, Default)]
pub struct Stats {
    clients: AtomicU64,
    dropped: AtomicU64,
}

impl Stats {
    /// Viewers connected now.
    pub fn clients(&self) -> u64 {
        self.clients.load(Ordering::Relaxed)
    }
    /// Messages that did not reach a viewer since the server started (a viewer's queue
    /// was full, or the server thread fell behind the writer).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
    fn drop_one(&self) {
        self.dropped.fetch_add(1, Ordering::Relaxed);
    }
}

/// Why the live view could not start (the message names the flag and the address).
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// Not an address.
    #[error(
        "--live {given}: {detail}; expected HOST:PORT such as {DEFAULT_ADDR}, or a port alone (which listens on loopback)"
    )]
    Address {
        /// What was given.
        given: String,
        /// What is wrong with it.
        detail: String,
    },
    /// The address cannot be listened on (in use, not this machine's, privileged).
    #[error("--live {addr}: cannot listen there: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The system's reason.
        source: std::io::Error,
    },
    /// The server's thread or runtime could not start.
    #[error("--live {addr}: cannot start the live view: {source}")]
    Start {
        /// The address.
        addr: SocketAddr,
        /// The system's reason.
        source: std::io::Error,
    },
}

/// The address `--live` means: a port alone (`8765`, `:8765`) is loopback
/// (127.0.0.1); `HOST:PORT` is resolved and bound as given.
pub fn parse_addr(given: &str) -> Result<SocketAddr, LiveError> {
    let s = given.trim();
    let bad = |detail: String| LiveError::Address { given: given.to_string(), detail };
    let port_only = s.strip_prefix(':').unwrap_or(s);
    if !port_only.is_empty() && port_only.bytes().all(|b| b.is_ascii_digit()) {
        let port: u16 = port_only.parse().map_err(|_| bad(format!("port {port_only} is above 65535")))?;
        return Ok(SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port));
    }
    if let Ok(a) = s.parse::<SocketAddr>() {
        return Ok(a);
    }
    if !s.contains(':') {
        return Err(bad("no port".into()));
    }
    let mut addrs = s.to_socket_addrs().map_err(|e| bad(format!("not an address ({e})")))?;
    addrs.next().ok_or_else(|| bad("the host name resolves to no address".into()))
}

/// One written message handed from the writer thread to the server thread.
struct Frame {
    topic: Topic,
    /// Not a sample of the decimated channel: for the full-rate channel only.
    full_only: bool,
    log_time: u64,
    payload: Box<[u8]>,
}

/// Per topic: whether some viewer subscribes to its full-rate channel (the writer
/// side hands over every sample only then).
#[derive(Debug, Default)]
struct Wanted {
    full: [AtomicBool; Topic::COUNT],
}

fn topic_index(t: Topic) -> usize {
    Topic::ALL.iter().position(|&x| x == t).unwrap_or(0)
}

/// The live view's end of one run's recording writer: give it to
/// [`recording::RecordingWriter::create_observed`]. Runs on the writer thread and never
/// waits: a message the server thread has no room for is dropped and counted.
pub struct Feed {
    producer: rtrb::Producer<Frame>,
    wanted: Arc<Wanted>,
    stats: Arc<Stats>,
    every: u32,
}

impl rec::Observer for Feed {
    fn written(&mut self, topic: Topic, sequence: u32, log_time: u64, payload: &[u8]) {
        let per_tick = topic.has_seq();
        let decimated = !per_tick || sequence.is_multiple_of(self.every);
        let full = per_tick && self.wanted.full[topic_index(topic)].load(Ordering::Relaxed);
        if !decimated && !full {
            return;
        }
        let frame = Frame { topic, full_only: !decimated, log_time, payload: payload.into() };
        if self.producer.push(frame).is_err() {
            self.stats.drop_one();
        }
    }
}

enum Command {
    /// A run starts: its sensor channels and its feed.
    Run { channels: Vec<String>, frames: rtrb::Consumer<Frame> },
    /// Send what is left (for at most `linger`), close every connection, stop.
    Shutdown { linger: Duration },
}

/// The live-view server: listening from [`LiveServer::start`] on, serving every run
/// given a [`LiveServer::feed`], until [`LiveServer::shutdown`] (or drop).
pub struct LiveServer {
    addr: SocketAddr,
    stats: Arc<Stats>,
    wanted: Arc<Wanted>,
    commands: mpsc::UnboundedSender<Command>,
    thread: Option<JoinHandle<()>>,
}

impl LiveServer {
    /// Listens on `addr` (bound before this returns, so a port in use is an error
    /// here) and starts the server thread.
    pub fn start(addr: SocketAddr) -> Result<LiveServer, LiveError> {
        let listener = std::net::TcpListener::bind(addr).map_err(|source| LiveError::Bind { addr, source })?;
        let local = listener.local_addr().map_err(|source| LiveError::Bind { addr, source })?;
        listener.set_nonblocking(true).map_err(|source| LiveError::Start { addr, source })?;
        let stats = Arc::new(Stats::default());
        let wanted = Arc::new(Wanted::default());
        let (commands, rx) = mpsc::unbounded_channel();
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .map_err(|source| LiveError::Start { addr, source })?;
        let hub = Hub::new(Arc::clone(&stats), Arc::clone(&wanted));
        let thread = std::thread::Builder::new()
            .name("daq-live".into())
            .spawn(move || rt.block_on(serve(listener, rx, hub)))
            .map_err(|source| LiveError::Start { addr, source })?;
        Ok(LiveServer { addr: local, stats, wanted, commands, thread: Some(thread) })
    }

    /// The address listened on (the port chosen when `addr` had port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The counters (viewers, drops).
    pub fn stats(&self) -> &Arc<Stats> {
        &self.stats
    }

    /// The feed of a run whose recording has sensor channels `channels` and whose
    /// loop ticks every `period` [s]: what the recording writer hands its messages to.
    /// The decimated channels carry every `round(1 / (period · DEFAULT_RATE_HZ))`-th
    /// sample.
    pub fn feed(&self, channels: &[String], period: f64) -> Feed {
        let (producer, frames) = rtrb::RingBuffer::new(FEED_QUEUE);
        let _ = self.commands.send(Command::Run { channels: channels.to_vec(), frames });
        let every = (1.0 / (period * DEFAULT_RATE_HZ)).round().clamp(1.0, 1e6) as u32;
        Feed { producer, wanted: Arc::clone(&self.wanted), stats: Arc::clone(&self.stats), every }
    }

    /// Sends what the finished runs left to the viewers (waiting at most `linger` for
    /// slow ones), closes every connection and stops the server.
    pub fn shutdown(mut self, linger: Duration) {
        let _ = self.commands.send(Command::Shutdown { linger });
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        if let Some(t) = self.thread.take() {
            let _ = self.commands.send(Command::Shutdown { linger: Duration::ZERO });
            let _ = t.join();
        }
    }
}

/// An advertised channel.
#[derive(Clone)]
struct Channel {
    id: u32,
    topic: Topic,
    full: bool,
    schema: String,
}

impl Channel {
    fn name(&self) -> String {
        if self.full {
            format!("{}{FULL_RATE_SUFFIX}", self.topic.name())
        } else {
            self.topic.name().to_string()
        }
    }
    fn advertisement(&self) -> Value {
        json!({
            "id": self.id,
            "topic": self.name(),
            "encoding": "json",
            "schemaName": self.topic.schema_name(),
            "schema": self.schema,
            "schemaEncoding": "jsonschema",
        })
    }
}

/// Messages to one viewer's connection task.
enum Control {
    Text(String),
    Close,
}

struct Client {
    control: mpsc::UnboundedSender<Control>,
    data: mpsc::Sender<WsMessage>,
    /// channel id -> subscription id.
    subs: HashMap<u32, u32>,
}

/// The server's state: channels, viewers and their subscriptions.
struct Hub {
    channels: Vec<Channel>,
    next_channel: u32,
    clients: HashMap<u64, Client>,
    next_client: u64,
    stats: Arc<Stats>,
    wanted: Arc<Wanted>,
    session: String,
}

impl Hub {
    fn new(stats: Arc<Stats>, wanted: Arc<Wanted>) -> Hub {
        let mut hub = Hub {
            channels: Vec::new(),
            next_channel: 1,
            clients: HashMap::new(),
            next_client: 1,
            stats,
            wanted,
            session: format!(
                "{}",
                std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis()).unwrap_or(0)
            ),
        };
        // Every schema but the sensors' is fixed: advertised from the start.
        for topic in Topic::ALL.into_iter().filter(|&t| t != Topic::Sensors) {
            hub.add_channels(topic, rec::schema_document(topic, &[]));
        }
        hub
    }

    fn add_channels(&mut self, topic: Topic, schema: String) -> Vec<Channel> {
        let fulls: &[bool] = if topic.has_seq() { &[false, true] } else { &[false] };
        let mut added = Vec::new();
        for &full in fulls {
            let c = Channel { id: self.next_channel, topic, full, schema: schema.clone() };
            self.next_channel += 1;
            self.channels.push(c.clone());
            added.push(c);
        }
        added
    }

    /// A run starts with sensor channels `channels`: (re-)advertise `/bench/sensors`
    /// if its schema changed.
    fn start_run(&mut self, channels: &[String]) {
        let schema = rec::schema_document(Topic::Sensors, channels);
        if self.channels.iter().any(|c| c.topic == Topic::Sensors && c.schema == schema) {
            return;
        }
        let old: Vec<u32> = self.channels.iter().filter(|c| c.topic == Topic::Sensors).map(|c| c.id).collect();
        self.channels.retain(|c| c.topic != Topic::Sensors);
        let added = self.add_channels(Topic::Sensors, schema);
        for client in self.clients.values_mut() {
            for id in &old {
                client.subs.remove(id);
            }
        }
        if !old.is_empty() {
            self.broadcast(json!({"op": "unadvertise", "channelIds": old}).to_string());
        }
        let adv: Vec<Value> = added.iter().map(Channel::advertisement).collect();
        self.broadcast(json!({"op": "advertise", "channels": adv}).to_string());
        self.update_wanted();
    }

    fn broadcast(&self, text: String) {
        for c in self.clients.values() {
            let _ = c.control.send(Control::Text(text.clone()));
        }
    }

    /// The full-rate flags the writer side reads.
    fn update_wanted(&self) {
        for topic in Topic::ALL {
            let any = self.channels.iter().filter(|c| c.topic == topic && c.full).any(|c| {
                let id = c.id;
                self.clients.values().any(|cl| cl.subs.contains_key(&id))
            });
            self.wanted.full[topic_index(topic)].store(any, Ordering::Relaxed);
        }
    }

    /// A written message to every viewer subscribed to its channel.
    fn dispatch(&mut self, f: &Frame) {
        let mut ids = [None, None];
        for c in &self.channels {
            if c.topic == f.topic {
                if c.full {
                    ids[1] = Some(c.id);
                } else if !f.full_only {
                    ids[0] = Some(c.id);
                }
            }
        }
        for client in self.clients.values() {
            for id in ids.iter().flatten() {
                let Some(&sub) = client.subs.get(id) else { continue };
                let mut b = Vec::with_capacity(13 + f.payload.len());
                b.push(0x01);
                b.extend_from_slice(&sub.to_le_bytes());
                b.extend_from_slice(&f.log_time.to_le_bytes());
                b.extend_from_slice(&f.payload);
                if let Err(mpsc::error::TrySendError::Full(_)) = client.data.try_send(WsMessage::binary(b)) {
                    self.stats.drop_one();
                }
            }
        }
    }

    /// What a viewer sent as text: subscribe and unsubscribe; anything else is refused.
    fn handle(&mut self, client: u64, text: &str) {
        let reply = |hub: &Hub, level: u8, message: String| {
            if let Some(c) = hub.clients.get(&client) {
                let _ = c
                    .control
                    .send(Control::Text(json!({"op": "status", "level": level, "message": message}).to_string()));
            }
        };
        let req: Value = match serde_json::from_str(text) {
            Ok(v) => v,
            Err(e) => return reply(self, 2, format!("not a JSON message: {e}")),
        };
        let op = req.get("op").and_then(Value::as_str).unwrap_or("");
        match op {
            "subscribe" => {
                let subs = req.get("subscriptions").and_then(Value::as_array).cloned().unwrap_or_default();
                for s in subs {
                    let (Some(id), Some(ch)) = (
                        s.get("id").and_then(Value::as_u64).and_then(|v| u32::try_from(v).ok()),
                        s.get("channelId").and_then(Value::as_u64).and_then(|v| u32::try_from(v).ok()),
                    ) else {
                        reply(self, 2, format!("subscribe: {s} needs an integer id and channelId"));
                        continue;
                    };
                    if !self.channels.iter().any(|c| c.id == ch) {
                        reply(self, 1, format!("subscribe: no channel {ch}"));
                        continue;
                    }
                    let Some(c) = self.clients.get_mut(&client) else { return };
                    if c.subs.values().any(|&v| v == id) {
                        reply(self, 2, format!("subscribe: subscription id {id} is in use"));
                        continue;
                    }
                    c.subs.insert(ch, id);
                }
                self.update_wanted();
            }
            "unsubscribe" => {
                let ids: Vec<u64> = req
                    .get("subscriptionIds")
                    .and_then(Value::as_array)
                    .map(|a| a.iter().filter_map(Value::as_u64).collect())
                    .unwrap_or_default();
                if let Some(c) = self.clients.get_mut(&client) {
                    c.subs.retain(|_, sub| !ids.contains(&u64::from(*sub)));
                }
                self.update_wanted();
            }
            other => reply(
                self,
                2,
                format!("{other:?} refused: this live view of the bench is read-only (subscribe and unsubscribe only)"),
            ),
        }
    }

    fn server_info(&self) -> String {
        json!({
            "op": "serverInfo",
            "name": format!("daq {} (DEHA bench, read-only)", env!("CARGO_PKG_VERSION")),
            "capabilities": [],
            "metadata": {
                "decimated_rate_hz": DEFAULT_RATE_HZ.to_string(),
                "full_rate_suffix": FULL_RATE_SUFFIX,
            },
            "sessionId": self.session,
        })
        .to_string()
    }

    fn advertise_all(&self) -> String {
        let adv: Vec<Value> = self.channels.iter().map(Channel::advertisement).collect();
        json!({"op": "advertise", "channels": adv}).to_string()
    }

    /// Whether every viewer's queue is empty.
    fn drained(&self) -> bool {
        self.clients.values().all(|c| c.data.capacity() == c.data.max_capacity())
    }
}

fn lock(hub: &Mutex<Hub>) -> std::sync::MutexGuard<'_, Hub> {
    hub.lock().unwrap_or_else(|p| p.into_inner())
}

/// The server thread: accepts viewers, takes runs' feeds, fans their messages out.
async fn serve(listener: std::net::TcpListener, mut commands: mpsc::UnboundedReceiver<Command>, hub: Hub) {
    let Ok(listener) = tokio::net::TcpListener::from_std(listener) else { return };
    let hub = Arc::new(Mutex::new(hub));
    // The feed being sent, then the runs waiting (a run's feed is drained before the
    // next run's is taken).
    let mut feeds: VecDeque<(Vec<String>, rtrb::Consumer<Frame>)> = VecDeque::new();
    let mut current: Option<rtrb::Consumer<Frame>> = None;
    let mut pump = tokio::time::interval(PUMP_INTERVAL);
    pump.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let linger = loop {
        tokio::select! {
            accepted = listener.accept() => {
                if let Ok((stream, _)) = accepted {
                    tokio::spawn(connection(stream, Arc::clone(&hub)));
                }
            }
            cmd = commands.recv() => match cmd {
                Some(Command::Run { channels, frames }) => feeds.push_back((channels, frames)),
                Some(Command::Shutdown { linger }) => break linger,
                None => break Duration::ZERO,
            },
            _ = pump.tick() => pump_feeds(&hub, &mut current, &mut feeds),
        }
    };
    // What the runs left, then the viewers' queues, for at most `linger`.
    let until = Instant::now() + linger;
    loop {
        pump_feeds(&hub, &mut current, &mut feeds);
        let done = current.is_none() && feeds.is_empty() && lock(&hub).drained();
        if done || Instant::now() >= until {
            break;
        }
        tokio::time::sleep(PUMP_INTERVAL).await;
    }
    let clients: Vec<mpsc::UnboundedSender<Control>> = lock(&hub).clients.values().map(|c| c.control.clone()).collect();
    for c in &clients {
        let _ = c.send(Control::Close);
    }
    // Let the connection tasks send their close frames.
    let until = Instant::now() + Duration::from_millis(200);
    while !lock(&hub).clients.is_empty() && Instant::now() < until {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Moves what the writer handed over to the viewers.
fn pump_feeds(
    hub: &Mutex<Hub>,
    current: &mut Option<rtrb::Consumer<Frame>>,
    feeds: &mut VecDeque<(Vec<String>, rtrb::Consumer<Frame>)>,
) {
    loop {
        if current.is_none() {
            let Some((channels, frames)) = feeds.pop_front() else { return };
            lock(hub).start_run(&channels);
            *current = Some(frames);
        }
        let Some(c) = current.as_mut() else { return };
        let mut h = lock(hub);
        while let Ok(f) = c.pop() {
            h.dispatch(&f);
        }
        drop(h);
        // The writer is gone and everything it wrote was sent: the run is over.
        if c.is_abandoned() && c.is_empty() {
            *current = None;
        } else {
            return;
        }
    }
}

/// The handshake's answer: the Foxglove subprotocol, or a refusal saying it is needed.
#[allow(clippy::result_large_err)] // the callback type is tungstenite's
fn negotiate(req: &Request, mut resp: Response) -> Result<Response, ErrorResponse> {
    let offered = req
        .headers()
        .get_all("sec-websocket-protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        let mut r = ErrorResponse::new(Some(format!(
            "this is the DEHA bench's live view: connect with the WebSocket subprotocol {SUBPROTOCOL} (Foxglove, Lichtblick)"
        )));
        *r.status_mut() = tokio_tungstenite::tungstenite::http::StatusCode::BAD_REQUEST;
        return Err(r);
    }
    if let Ok(v) = SUBPROTOCOL.parse() {
        resp.headers_mut().insert("sec-websocket-protocol", v);
    }
    Ok(resp)
}

/// Bounds the kernel's send buffer of a viewer's socket (what a stalled viewer holds).
fn limit_send_buffer(stream: &tokio::net::TcpStream) {
    let _ = socket2::SockRef::from(stream).set_send_buffer_size(SEND_BUFFER);
}

/// One viewer: handshake, serverInfo and advertise, then its requests and messages.
async fn connection(stream: tokio::net::TcpStream, hub: Arc<Mutex<Hub>>) {
    let _ = stream.set_nodelay(true);
    limit_send_buffer(&stream);
    let handshake = tokio_tungstenite::accept_hdr_async(stream, negotiate);
    let Ok(Ok(ws)) = tokio::time::timeout(Duration::from_secs(10), handshake).await else { return };
    let (mut sink, mut incoming) = ws.split();
    let (control, mut control_rx) = mpsc::unbounded_channel();
    let (data, mut data_rx) = mpsc::channel(CLIENT_QUEUE);
    let registered = {
        let mut h = lock(&hub);
        if h.clients.len() >= MAX_CLIENTS {
            None
        } else {
            let id = h.next_client;
            h.next_client += 1;
            let _ = control.send(Control::Text(h.server_info()));
            let _ = control.send(Control::Text(h.advertise_all()));
            h.clients.insert(id, Client { control, data, subs: HashMap::new() });
            h.stats.clients.fetch_add(1, Ordering::Relaxed);
            Some(id)
        }
    };
    let Some(id) = registered else {
        let message = format!("{MAX_CLIENTS} viewers are connected already; try later");
        let refusal = json!({"op": "status", "level": 2, "message": message});
        let _ = sink.send(WsMessage::text(refusal.to_string())).await;
        let _ = sink.close().await;
        return;
    };
    loop {
        tokio::select! {
            biased;
            c = control_rx.recv() => match c {
                Some(Control::Text(t)) => {
                    if sink.send(WsMessage::text(t)).await.is_err() {
                        break;
                    }
                }
                Some(Control::Close) | None => {
                    let _ = sink.close().await;
                    break;
                }
            },
            m = incoming.next() => match m {
                Some(Ok(WsMessage::Text(t))) => lock(&hub).handle(id, t.as_str()),
                Some(Ok(WsMessage::Binary(_))) => lock(&hub).handle(id, r#"{"op":"clientMessageData"}"#),
                Some(Ok(WsMessage::Close(_))) | Some(Err(_)) | None => break,
                Some(Ok(_)) => {}
            },
            d = data_rx.recv() => match d {
                Some(m) => {
                    if sink.send(m).await.is_err() {
                        break;
                    }
                }
                None => break,
            },
        }
    }
    let mut h = lock(&hub);
    h.clients.remove(&id);
    h.stats.clients.fetch_sub(1, Ordering::Relaxed);
    h.update_wanted();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_port_alone_is_loopback() {
        assert_eq!(parse_addr("8765").unwrap(), "127.0.0.1:8765".parse().unwrap());
        assert_eq!(parse_addr(":9000").unwrap(), "127.0.0.1:9000".parse().unwrap());
        assert_eq!(parse_addr(DEFAULT_ADDR).unwrap(), "127.0.0.1:8765".parse().unwrap());
        assert_eq!(parse_addr("0.0.0.0:8765").unwrap(), "0.0.0.0:8765".parse().unwrap());
        assert_eq!(parse_addr("[::1]:8765").unwrap(), "[::1]:8765".parse().unwrap());
    }

    #[test]
    fn bad_addresses_name_the_flag_and_what_was_given() {
        for bad in ["", "localhost", "127.0.0.1:", "99999", "127.0.0.1:99999"] {
            let e = parse_addr(bad).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--live {bad}:")), "{bad:?}: {e}");
        }
    }

    #[test]
    fn the_decimated_channel_takes_every_tenth_sample_and_the_full_one_all_when_wanted() {
        let stats = Arc::new(Stats::default());
        let wanted = Arc::new(Wanted::default());
        let (producer, mut frames) = rtrb::RingBuffer::new(64);
        let mut feed = Feed { producer, wanted: Arc::clone(&wanted), stats: Arc::clone(&stats), every: 10 };
        use rec::Observer;
        for k in 0..20u32 {
            feed.written(Topic::Sensors, k, u64::from(k), b"{}");
        }
        feed.written(Topic::Events, 3, 3, b"{}");
        let got: Vec<(u64, bool)> =
            std::iter::from_fn(|| frames.pop().ok()).map(|f| (f.log_time, f.full_only)).collect();
        assert_eq!(got, vec![(0, false), (10, false), (3, false)]);
        wanted.full[topic_index(Topic::Sensors)].store(true, Ordering::Relaxed);
        for k in 0..3u32 {
            feed.written(Topic::Sensors, k, u64::from(k), b"{}");
        }
        let got: Vec<bool> = std::iter::from_fn(|| frames.pop().ok()).map(|f| f.full_only).collect();
        assert_eq!(got, vec![false, true, true]);
        // A full ring drops, counted, and never blocks.
        for k in 0..100u32 {
            feed.written(Topic::Events, k, 0, b"{}");
        }
        assert_eq!(stats.dropped(), 100 - 64);
    }
}
