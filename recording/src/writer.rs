//! The recording writer: a wait-free queue on the loop side, a writer thread that
//! serialises, compresses and writes.
//!
//! Crash safety, in order of the traps it avoids:
//! - Chunks are closed by *sample time* (every message of a chunk has `t` in one
//!   whole second `[k, k+1)`), not by size, and each closed chunk is written and the
//!   file buffer flushed at once; a chunk open for longer than `sync_interval` of
//!   wall time is closed too. The file is `fsync`ed on a wall-clock timer
//!   (`sync_interval`, 1 s), so a power loss costs at most about two seconds and a
//!   killed process at most one.
//! - Chunks are assembled in memory (`mcap`'s buffered mode, no seeking), so the file
//!   only ever holds complete chunk records plus, at worst, one partly written one at
//!   its very end; never a placeholder header.
//! - zstd runs on the writer thread only (`compression_threads(0)`: no zstd workers).
//! - Chunk indexes grow in memory with the file; very long runs rotate to a new file
//!   every `rotate_after_s` of sample time (default 24 h) so they stay bounded.
//! - The file is `F.mcap.active` while written and renamed to `F.mcap` when closed.

use super::error::{panic_text, RecordingError};
use super::json::{push_f64, push_str, push_u64};
use super::messages::{
    Attachment, Command, Controller, Event, EventKind, Health, Message, RunMetadata, Sensors, Setpoint, ValveEdge,
    MAX_CHANNELS, METADATA_NAME, VALVES,
};
use super::schema::{schema_document, Topic, COST_FIELDS};

/// Index of `t_sent` among the command topic's fields (its fault episodes).
const T_SENT_FIELD: usize = 12;
use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Sees every message of a recording as the writer writes it, on the writer's thread
/// (the live stream of `daq run --live` is one). It must not block: the writer's queue
/// fills while it waits, and a full queue loses samples.
pub trait Observer: Send {
    /// `payload` (the JSON exactly as written) was written on `topic` with MCAP
    /// `sequence` and `log_time` (Unix epoch, ns).
    fn written(&mut self, topic: Topic, sequence: u32, log_time: u64, payload: &[u8]);
}

/// Suffix of a recording being written.
pub const ACTIVE_SUFFIX: &str = ".active";

/// Tuning of the writer; the defaults suit a 1 kHz bench.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    /// Messages the queue holds: 32768 (about 8 s of a 1 kHz loop at 4 messages per
    /// tick, 9 MB), so a disk stall of several seconds costs nothing.
    pub queue_capacity: usize,
    /// zstd level (1..=19; 3 is zstd's default and keeps up easily).
    pub zstd_level: u32,
    /// Wall-clock period of `fsync` and the longest a chunk stays open.
    pub sync_interval: Duration,
    /// Start a new file after this much sample time (`None`: never).
    pub rotate_after_s: Option<f64>,
    /// How long the writer thread sleeps when the queue is empty.
    pub poll_interval: Duration,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            queue_capacity: 32_768,
            zstd_level: 3,
            sync_interval: Duration::from_secs(1),
            rotate_after_s: Some(86_400.0),
            poll_interval: Duration::from_millis(1),
        }
    }
}

/// What a closed recording contains.
#[derive(Clone, Debug, PartialEq)]
pub struct WriteSummary {
    /// Files written, in order (more than one only after rotation).
    pub files: Vec<PathBuf>,
    /// Messages written per topic (index: [`Topic`] order), events emitted by the
    /// writer itself included.
    pub messages: [u64; Topic::COUNT],
    /// Messages the queue had to refuse (queue full), per topic.
    pub dropped: [u64; Topic::COUNT],
    /// Chunks written.
    pub chunks: u64,
    /// CPU time the writer thread used (Linux; `None` elsewhere).
    pub writer_cpu: Option<Duration>,
}

struct Shared {
    dropped: [AtomicU64; Topic::COUNT],
    closing: AtomicBool,
    failed: AtomicBool,
    /// The failure was a full disk ([`RecordingError::is_storage_full`]).
    storage_full: AtomicBool,
}

/// Writes one recording. Created on the loop's side; [`push`](Self::push) never
/// blocks and never allocates (a full queue is counted, reported in the next
/// `/bench/health` message and as a `warning` event `logger_queue_full`).
pub struct RecordingWriter {
    producer: rtrb::Producer<Message>,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<Result<WriteSummary, RecordingError>>>,
    path: PathBuf,
    capacity: usize,
    channels: usize,
}

/// The file a recording `F.mcap` is written to until it is closed: `F.mcap.active`.
pub fn active_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(ACTIVE_SUFFIX);
    PathBuf::from(s)
}

/// Path of part `n` (1-based) of a rotated recording: `F.mcap`, `F.part002.mcap`, ...
pub fn part_path(path: &Path, n: u32) -> PathBuf {
    if n <= 1 {
        return path.to_path_buf();
    }
    let s = path.to_string_lossy();
    let stem = s.strip_suffix(".mcap").unwrap_or(&s);
    PathBuf::from(format!("{stem}.part{n:03}.mcap"))
}

pub(crate) fn mcap_options(level: u32) -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(level)
        .compression_threads(0)
        .chunk_size(None)
        .disable_seeking(true)
        .profile("")
        .library(format!("deha-bench/{}", env!("CARGO_PKG_VERSION")))
}

pub(crate) type McapSink = mcap::Writer<mcap::write::NoSeek<BufWriter<File>>>;

/// Opens `active` (must not exist) for an MCAP writer; returns the writer and a
/// second handle to the file for `fsync`.
pub(crate) fn open_mcap(active: &Path, level: u32) -> Result<(McapSink, File), RecordingError> {
    let file =
        OpenOptions::new().write(true).create_new(true).open(active).map_err(|e| RecordingError::io(active, e))?;
    let sync = file.try_clone().map_err(|e| RecordingError::io(active, e))?;
    let w = mcap_options(level)
        .create(mcap::write::NoSeek::new(BufWriter::with_capacity(1 << 18, file)))
        .map_err(|e| RecordingError::Mcap { file: active.into(), source: e })?;
    Ok((w, sync))
}

/// Renames `from` to `to` after syncing, then syncs the directory so the rename
/// survives a power loss.
pub(crate) fn commit(sync: &File, from: &Path, to: &Path) -> Result<(), RecordingError> {
    sync.sync_all().map_err(|e| RecordingError::io(from, e))?;
    std::fs::rename(from, to).map_err(|e| RecordingError::io(to, e))?;
    if let Some(dir) = to.parent() {
        let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

fn validate_channels(path: &Path, channels: &[String]) -> Result<(), RecordingError> {
    let bad = |detail: String| Err(RecordingError::InvalidInput { file: path.into(), detail });
    if channels.len() > MAX_CHANNELS {
        return bad(format!("{} sensor channels; a recording holds at most {MAX_CHANNELS}", channels.len()));
    }
    let mut seen = std::collections::HashSet::new();
    for c in channels {
        if c.is_empty() || c.chars().any(char::is_control) {
            return bad(format!("sensor channel name {c:?} is empty or has control characters"));
        }
        if c == "seq" || c == "t" {
            return bad(format!("sensor channel name {c:?} is reserved (seq and t are in every message)"));
        }
        if !seen.insert(c.as_str()) {
            return bad(format!("sensor channel {c:?} appears twice"));
        }
    }
    Ok(())
}

impl RecordingWriter {
    /// Starts a recording that will be `path` (`F.mcap`) once finished; until then it
    /// is `F.mcap.active`. Writes the header, the `run` metadata, the attachments and
    /// the six schemas and channels before returning, so configuration errors show
    /// here. `channels` are the sensor channels in the order of [`Sensors::values`].
    pub fn create(
        path: impl AsRef<Path>,
        metadata: &RunMetadata,
        attachments: &[Attachment],
        channels: &[String],
    ) -> Result<RecordingWriter, RecordingError> {
        Self::create_with(path, metadata, attachments, channels, WriterOptions::default())
    }

    /// [`create`](Self::create) with explicit options.
    pub fn create_with(
        path: impl AsRef<Path>,
        metadata: &RunMetadata,
        attachments: &[Attachment],
        channels: &[String],
        options: WriterOptions,
    ) -> Result<RecordingWriter, RecordingError> {
        Self::create_observed(path, metadata, attachments, channels, options, None)
    }

    /// [`create_with`](Self::create_with), with an [`Observer`] that sees every message
    /// as it is written (the live stream of `daq run --live`).
    pub fn create_observed(
        path: impl AsRef<Path>,
        metadata: &RunMetadata,
        attachments: &[Attachment],
        channels: &[String],
        options: WriterOptions,
        observer: Option<Box<dyn Observer>>,
    ) -> Result<RecordingWriter, RecordingError> {
        let path = path.as_ref().to_path_buf();
        validate_channels(&path, channels)?;
        let Some(start_ns) = metadata.started_unix_ns() else {
            return Err(RecordingError::InvalidInput {
                file: path,
                detail: format!("run metadata started_utc = {:?} is not RFC 3339", metadata.started_utc),
            });
        };
        if options.queue_capacity < 2 {
            return Err(RecordingError::InvalidInput {
                file: path,
                detail: "queue capacity must be at least 2".into(),
            });
        }
        if path.exists() {
            return Err(RecordingError::AlreadyExists {
                file: path,
                hint: "a recording is never overwritten; choose another --out".into(),
            });
        }
        let active = active_path(&path);
        if active.exists() {
            return Err(RecordingError::AlreadyExists {
                file: active.clone(),
                hint: format!(
                    "it is left over from a run that did not finish: run `daq recover {}` first",
                    active.display()
                ),
            });
        }
        let shared = Arc::new(Shared {
            dropped: Default::default(),
            closing: AtomicBool::new(false),
            failed: AtomicBool::new(false),
            storage_full: AtomicBool::new(false),
        });
        let mut state = WriterState {
            shared: shared.clone(),
            sink: None,
            start_ns,
            channels: channels.to_vec(),
            sensor_keys: channels
                .iter()
                .map(|c| {
                    let mut k = vec![b','];
                    push_str(&mut k, c);
                    k.push(b':');
                    k
                })
                .collect(),
            buf: Vec::with_capacity(1024),
            counts: [0; Topic::COUNT],
            chunks: 0,
            last_t: 0.0,
            faults: HashMap::new(),
            pending: Vec::new(),
            reported_dropped: [0; Topic::COUNT],
            last_drop_report: None,
            metadata: metadata.clone(),
            attachments: attachments.to_vec(),
            options: options.clone(),
            part: 1,
            files: Vec::new(),
            final_path: path.clone(),
            error: None,
            observer,
        };
        if let Err(e) = state.open_part(None) {
            // Nothing of the run is in it yet: leave no `.active` file that would block
            // the next attempt (on a full disk the header may not have fitted).
            let _ = std::fs::remove_file(&active);
            return Err(e);
        }
        let (producer, consumer) = rtrb::RingBuffer::<Message>::new(options.queue_capacity);
        let thread = std::thread::Builder::new()
            .name("recording-writer".into())
            .spawn(move || {
                let file = state.final_path.clone();
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || state.run(consumer)));
                match r {
                    Ok(r) => r,
                    Err(p) => Err(RecordingError::Internal { file, detail: panic_text(&*p) }),
                }
            })
            .map_err(|e| RecordingError::io(&path, e))?;
        Ok(RecordingWriter {
            producer,
            shared,
            thread: Some(thread),
            path,
            capacity: options.queue_capacity,
            channels: channels.len(),
        })
    }

    /// Queues a message; never blocks, never allocates. Returns `false` if the queue
    /// was full: the message is counted as dropped and reported (health + event).
    #[inline]
    pub fn push(&mut self, message: impl Into<Message>) -> bool {
        let m = message.into();
        let topic = m.topic_index();
        match self.producer.push(m) {
            Ok(()) => true,
            Err(_) => {
                self.shared.dropped[topic].fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Queues a message, waiting (sleeping 0.2 ms at a time) for room instead of
    /// dropping it: for producers that must not lose data and may be slowed (a run at
    /// full speed, an export). Gives up, like [`push`](Self::push), once the writer
    /// thread has failed.
    pub fn push_waiting(&mut self, message: impl Into<Message>) -> bool {
        while self.free_slots() == 0 && !self.failed() {
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
        self.push(message)
    }

    /// Messages waiting in the queue (for `Health::queue_depth`).
    pub fn queue_depth(&self) -> usize {
        self.capacity - self.producer.slots()
    }

    /// Free places in the queue.
    pub fn free_slots(&self) -> usize {
        self.producer.slots()
    }

    /// Messages refused so far because the queue was full (all topics).
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.iter().map(|d| d.load(Ordering::Relaxed)).sum()
    }

    /// Whether the writer thread stopped on an error ([`finish`](Self::finish) tells which).
    pub fn failed(&self) -> bool {
        self.shared.failed.load(Ordering::Acquire)
    }

    /// Whether the writer thread stopped because the disk is full (a subset of
    /// [`failed`](Self::failed)). The `.active` file then holds every chunk written
    /// before, and `daq recover` rebuilds it once there is room.
    pub fn storage_full(&self) -> bool {
        self.shared.storage_full.load(Ordering::Relaxed)
    }

    /// Number of sensor channels this writer was created with.
    pub fn channel_count(&self) -> usize {
        self.channels
    }

    /// The final path (`F.mcap`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes everything queued, closes the file (summary, statistics, indexes),
    /// syncs it and renames `F.mcap.active` to `F.mcap`.
    pub fn finish(mut self) -> Result<WriteSummary, RecordingError> {
        self.close()
    }

    fn close(&mut self) -> Result<WriteSummary, RecordingError> {
        self.shared.closing.store(true, Ordering::Release);
        match self.thread.take() {
            Some(t) => match t.join() {
                Ok(r) => r,
                Err(p) => Err(RecordingError::Internal { file: self.path.clone(), detail: panic_text(&*p) }),
            },
            None => Err(RecordingError::InvalidInput { file: self.path.clone(), detail: "already finished".into() }),
        }
    }
}

impl Drop for RecordingWriter {
    /// A writer dropped without [`finish`](RecordingWriter::finish) (a panic in the
    /// loop, an early return) still closes its file properly.
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.close();
        }
    }
}

struct Sink {
    mcap: McapSink,
    sync: File,
    active: PathBuf,
    final_path: PathBuf,
    channel_ids: [u16; Topic::COUNT],
    chunk_open: bool,
    chunk_end_t: f64,
    chunk_opened: Instant,
    dirty: bool,
    last_sync: Instant,
    part_start_t: Option<f64>,
}

struct WriterState {
    shared: Arc<Shared>,
    sink: Option<Sink>,
    start_ns: u64,
    channels: Vec<String>,
    sensor_keys: Vec<Vec<u8>>,
    buf: Vec<u8>,
    counts: [u64; Topic::COUNT],
    chunks: u64,
    last_t: f64,
    /// Fault episodes in progress: (topic, field index) -> bad samples so far.
    faults: HashMap<(usize, usize), u64>,
    /// Events generated while handling a message, written right after it.
    pending: Vec<Event>,
    reported_dropped: [u64; Topic::COUNT],
    last_drop_report: Option<Instant>,
    metadata: RunMetadata,
    attachments: Vec<Attachment>,
    options: WriterOptions,
    part: u32,
    files: Vec<PathBuf>,
    final_path: PathBuf,
    error: Option<RecordingError>,
    observer: Option<Box<dyn Observer>>,
}

fn mcap_err(file: &Path) -> impl Fn(mcap::McapError) -> RecordingError + '_ {
    move |e| RecordingError::Mcap { file: file.to_path_buf(), source: e }
}

fn field_name(topic: Topic, i: usize, channels: &[String]) -> String {
    match topic {
        Topic::Sensors => channels.get(i).cloned().unwrap_or_default(),
        _ => super::schema::fields(topic).get(i).map(|s| s.name.to_string()).unwrap_or_else(|| "t".into()),
    }
}

impl WriterState {
    /// Opens part `self.part`; `previous` is the path of the part before it.
    fn open_part(&mut self, previous: Option<&Path>) -> Result<(), RecordingError> {
        let final_path = part_path(&self.final_path, self.part);
        let active = active_path(&final_path);
        let (mut w, sync) = open_mcap(&active, self.options.zstd_level)?;
        let e = |er| RecordingError::Mcap { file: active.clone(), source: er };
        let mut map = self.metadata.to_map();
        if self.part > 1 {
            map.insert("part".into(), self.part.to_string());
            if let Some(p) = previous.and_then(|p| p.file_name()) {
                map.insert("previous_part".into(), p.to_string_lossy().into_owned());
            }
        }
        w.write_metadata(&mcap::records::Metadata { name: METADATA_NAME.into(), metadata: map }).map_err(&e)?;
        for a in &self.attachments {
            w.attach(&mcap::Attachment {
                log_time: self.start_ns,
                create_time: self.start_ns,
                name: a.name.clone(),
                media_type: a.media_type.clone(),
                data: std::borrow::Cow::Borrowed(&a.data),
            })
            .map_err(&e)?;
        }
        let mut channel_ids = [0u16; Topic::COUNT];
        for topic in Topic::ALL {
            let doc = schema_document(topic, &self.channels);
            let sid = w.add_schema(topic.schema_name(), "jsonschema", doc.as_bytes()).map_err(&e)?;
            channel_ids[topic.index()] = w.add_channel(sid, topic.name(), "json", &BTreeMap::new()).map_err(&e)?;
        }
        // Schemas and channels went into a chunk: write it out now, so even a run
        // killed within its first second leaves a file that says what it is.
        w.flush().map_err(&e)?;
        sync.sync_data().map_err(|er| RecordingError::io(&active, er))?;
        self.sink = Some(Sink {
            mcap: w,
            sync,
            active,
            final_path,
            channel_ids,
            chunk_open: false,
            chunk_end_t: 0.0,
            chunk_opened: Instant::now(),
            dirty: false,
            last_sync: Instant::now(),
            part_start_t: None,
        });
        Ok(())
    }

    fn run(mut self, mut consumer: rtrb::Consumer<Message>) -> Result<WriteSummary, RecordingError> {
        let sh = self.shared.clone();
        let shared: &Shared = &sh;
        loop {
            let mut n = 0;
            while let Ok(m) = consumer.pop() {
                if self.error.is_none() {
                    if let Err(e) = self.handle(m) {
                        self.fail(e, shared);
                    }
                }
                n += 1;
                if n >= 4096 {
                    break;
                }
            }
            if self.error.is_none() {
                if let Err(e) = self.housekeeping(shared, false) {
                    self.fail(e, shared);
                }
            }
            if n == 0 {
                if shared.closing.load(Ordering::Acquire) && consumer.is_empty() {
                    break;
                }
                std::thread::sleep(self.options.poll_interval);
            }
        }
        if self.error.is_none() {
            if let Err(e) = self.housekeeping(shared, true).and_then(|_| self.close_part()) {
                self.fail(e, shared);
            }
        }
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        Ok(WriteSummary {
            files: std::mem::take(&mut self.files),
            messages: self.counts,
            dropped: std::array::from_fn(|i| shared.dropped[i].load(Ordering::Relaxed)),
            chunks: self.chunks,
            writer_cpu: thread_cpu_time(),
        })
    }

    fn fail(&mut self, e: RecordingError, shared: &Shared) {
        if e.is_storage_full() {
            shared.storage_full.store(true, Ordering::Relaxed);
        }
        // Release: whoever sees `failed` also sees `storage_full`.
        shared.failed.store(true, Ordering::Release);
        if self.error.is_none() {
            self.error = Some(e);
        }
    }

    /// Timers: report drops, close a chunk left open too long, fsync.
    fn housekeeping(&mut self, shared: &Shared, last: bool) -> Result<(), RecordingError> {
        let due = last || self.last_drop_report.is_none_or(|t| t.elapsed() >= self.options.sync_interval);
        if due {
            let mut reported = false;
            for (i, topic) in Topic::ALL.into_iter().enumerate() {
                let d = shared.dropped[i].load(Ordering::Relaxed);
                if d > self.reported_dropped[i] {
                    let ev = Event::new(self.last_t, EventKind::Warning, "logger_queue_full")
                        .with("topic", topic.name())
                        .with("dropped", d - self.reported_dropped[i])
                        .with("dropped_total", d);
                    self.reported_dropped[i] = d;
                    self.write_event(&ev)?;
                    reported = true;
                }
            }
            if reported || self.last_drop_report.is_none() {
                self.last_drop_report = Some(Instant::now());
            }
        }
        let interval = self.options.sync_interval;
        let sink = self.sink.as_mut().expect("sink is open while running");
        if sink.chunk_open && sink.chunk_opened.elapsed() >= interval {
            sink.mcap.flush().map_err(mcap_err(&sink.active))?;
            sink.chunk_open = false;
            sink.dirty = true;
            self.chunks += 1;
        }
        if sink.dirty && sink.last_sync.elapsed() >= interval {
            sink.sync.sync_data().map_err(|e| RecordingError::io(&sink.active, e))?;
            sink.dirty = false;
            sink.last_sync = Instant::now();
        }
        Ok(())
    }

    fn close_part(&mut self) -> Result<(), RecordingError> {
        let Some(mut sink) = self.sink.take() else { return Ok(()) };
        if sink.chunk_open {
            self.chunks += 1;
        }
        sink.mcap.finish().map_err(mcap_err(&sink.active))?;
        drop(sink.mcap);
        commit(&sink.sync, &sink.active, &sink.final_path)?;
        self.files.push(sink.final_path);
        Ok(())
    }

    fn handle(&mut self, m: Message) -> Result<(), RecordingError> {
        let t = m.t();
        if !t.is_finite() {
            // Without a time the message cannot be placed: drop it, say so.
            let topic = topic_of(&m);
            self.fault(topic, usize::MAX, "t", t, seq_of(&m), "message dropped");
            return self.flush_pending();
        }
        self.before_write(t)?;
        match m {
            Message::Sensors(s) => self.write_sensors(&s)?,
            Message::Command(c) => self.write_command(&c)?,
            Message::Controller(c) => self.write_controller(&c)?,
            Message::Setpoint(s) => self.write_setpoint(&s)?,
            Message::Event(e) => self.write_event(&e)?,
            Message::Health(h) => self.write_health(&h)?,
            Message::ValveEdge(e) => self.write_valve_edge(&e)?,
        }
        self.flush_pending()
    }

    fn flush_pending(&mut self) -> Result<(), RecordingError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        for ev in std::mem::take(&mut self.pending) {
            self.write_event(&ev)?;
        }
        Ok(())
    }

    /// Closes the chunk at a whole second of sample time; rotates when due.
    fn before_write(&mut self, t: f64) -> Result<(), RecordingError> {
        self.last_t = self.last_t.max(t);
        let sink = self.sink.as_mut().expect("sink is open while running");
        if sink.chunk_open && t >= sink.chunk_end_t {
            sink.mcap.flush().map_err(mcap_err(&sink.active))?;
            sink.chunk_open = false;
            sink.dirty = true;
            self.chunks += 1;
            if let (Some(limit), Some(t0)) = (self.options.rotate_after_s, sink.part_start_t) {
                if t - t0 >= limit {
                    self.rotate(t)?;
                }
            }
        }
        let sink = self.sink.as_mut().expect("sink is open while running");
        if sink.part_start_t.is_none() {
            sink.part_start_t = Some(t);
        }
        if !sink.chunk_open {
            sink.chunk_open = true;
            sink.chunk_end_t = t.floor() + 1.0;
            sink.chunk_opened = Instant::now();
        }
        Ok(())
    }

    fn rotate(&mut self, t: f64) -> Result<(), RecordingError> {
        let next = part_path(&self.final_path, self.part + 1);
        let note = Event::new(t, EventKind::Note, "file_rotated")
            .with("next_part", next.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default());
        self.write_event_raw(&note)?;
        let prev = part_path(&self.final_path, self.part);
        self.close_part()?;
        self.part += 1;
        self.open_part(Some(&prev))
    }

    fn log_time(&self, t: f64) -> u64 {
        let ns = self.start_ns as i128 + (t * 1e9).round() as i128;
        ns.clamp(0, u64::MAX as i128) as u64
    }

    fn emit(&mut self, topic: Topic, seq: u64, t: f64) -> Result<(), RecordingError> {
        let log_time = self.log_time(t);
        let sink = self.sink.as_mut().expect("sink is open while running");
        let header = mcap::records::MessageHeader {
            channel_id: sink.channel_ids[topic.index()],
            sequence: seq as u32,
            log_time,
            publish_time: log_time,
        };
        sink.mcap.write_to_known_channel(&header, &self.buf).map_err(mcap_err(&sink.active))?;
        self.counts[topic.index()] += 1;
        if let Some(o) = self.observer.as_mut() {
            o.written(topic, header.sequence, log_time, &self.buf);
        }
        Ok(())
    }

    /// Records a non-finite value: an event at the start of each fault episode.
    fn fault(&mut self, topic: Topic, field: usize, name: &str, v: f64, seq: Option<u64>, action: &str) {
        let key = (topic.index(), field);
        let n = self.faults.entry(key).or_insert(0);
        *n += 1;
        if *n == 1 {
            let value = if v.is_nan() {
                "NaN"
            } else if v > 0.0 {
                "Infinity"
            } else {
                "-Infinity"
            };
            let mut ev = if topic == Topic::Sensors {
                Event::new(self.last_t, EventKind::Warning, "sensor_fault").with("channel", name)
            } else {
                Event::new(self.last_t, EventKind::Warning, "non_finite_value")
                    .with("topic", topic.name())
                    .with("field", name)
                    .with("action", action)
            };
            ev = ev.with("value", value);
            if let Some(s) = seq {
                ev = ev.with("seq", s);
            }
            self.pending.push(ev);
        }
    }

    /// Ends a fault episode (the value is finite again).
    #[inline]
    fn clear(&mut self, topic: Topic, field: usize, seq: Option<u64>) {
        if self.faults.is_empty() {
            return;
        }
        if let Some(n) = self.faults.remove(&(topic.index(), field)) {
            let name = field_name(topic, field, &self.channels);
            let mut ev = if topic == Topic::Sensors {
                Event::new(self.last_t, EventKind::Note, "sensor_fault_cleared").with("channel", name)
            } else {
                Event::new(self.last_t, EventKind::Note, "non_finite_value_cleared")
                    .with("topic", topic.name())
                    .with("field", name)
            };
            ev = ev.with("samples", n);
            if let Some(s) = seq {
                ev = ev.with("seq", s);
            }
            self.pending.push(ev);
        }
    }

    fn begin(&mut self, seq: Option<u64>, t: f64) {
        self.buf.clear();
        self.buf.push(b'{');
        if let Some(seq) = seq {
            self.buf.extend_from_slice(b"\"seq\":");
            push_u64(&mut self.buf, seq);
            self.buf.extend_from_slice(b",\"t\":");
        } else {
            self.buf.extend_from_slice(b"\"t\":");
        }
        push_f64(&mut self.buf, t);
    }

    fn num(&mut self, key: &str, v: f64) {
        self.buf.extend_from_slice(b",\"");
        self.buf.extend_from_slice(key.as_bytes());
        self.buf.extend_from_slice(b"\":");
        push_f64(&mut self.buf, v);
    }

    fn int(&mut self, key: &str, v: u64) {
        self.buf.extend_from_slice(b",\"");
        self.buf.extend_from_slice(key.as_bytes());
        self.buf.extend_from_slice(b"\":");
        push_u64(&mut self.buf, v);
    }

    fn text(&mut self, key: &str, v: &str) {
        self.buf.extend_from_slice(b",\"");
        self.buf.extend_from_slice(key.as_bytes());
        self.buf.extend_from_slice(b"\":");
        push_str(&mut self.buf, v);
    }

    fn write_sensors(&mut self, s: &Sensors) -> Result<(), RecordingError> {
        self.begin(Some(s.seq), s.t);
        for i in 0..self.channels.len() {
            let v = s.values[i];
            if v.is_finite() {
                self.buf.extend_from_slice(&self.sensor_keys[i]);
                push_f64(&mut self.buf, v);
                self.clear(Topic::Sensors, i, Some(s.seq));
            } else {
                let name = self.channels[i].clone();
                self.fault(Topic::Sensors, i, &name, v, Some(s.seq), "field omitted");
            }
        }
        self.buf.push(b'}');
        self.emit(Topic::Sensors, s.seq, s.t)
    }

    fn write_command(&mut self, c: &Command) -> Result<(), RecordingError> {
        self.begin(Some(c.seq), c.t);
        for (i, name) in VALVES.iter().enumerate() {
            self.int(name, (c.valves[i] != 0) as u64);
        }
        self.text("mode", c.mode.as_str());
        if let Some(v) = c.t_sent {
            if v.is_finite() {
                self.num("t_sent", v);
                self.clear(Topic::Command, T_SENT_FIELD, Some(c.seq));
            } else {
                self.fault(Topic::Command, T_SENT_FIELD, "t_sent", v, Some(c.seq), "field omitted");
            }
        }
        self.buf.push(b'}');
        self.emit(Topic::Command, c.seq, c.t)
    }

    /// Checks required numbers; a non-finite one drops the message (FORMAT.md
    /// requires them) and opens a fault episode.
    fn required_finite(&mut self, topic: Topic, seq: Option<u64>, values: &[(usize, &'static str, f64)]) -> bool {
        let mut ok = true;
        for &(i, name, v) in values {
            if v.is_finite() {
                self.clear(topic, i, seq);
            } else {
                self.fault(topic, i, name, v, seq, "message dropped");
                ok = false;
            }
        }
        ok
    }

    fn write_controller(&mut self, c: &Controller) -> Result<(), RecordingError> {
        let fields = [(0, "x_ref", c.x_ref), (1, "e", c.e), (2, "u1", c.u1), (4, "v_sel", c.v_sel)];
        if !self.required_finite(Topic::Controller, Some(c.seq), &fields) {
            return Ok(());
        }
        self.begin(Some(c.seq), c.t);
        self.num("x_ref", c.x_ref);
        self.num("e", c.e);
        self.num("u1", c.u1);
        self.int("index", c.index as u64);
        self.num("v_sel", c.v_sel);
        self.text("chamber_mode", c.chamber_mode.name());
        // Pumps as text without allocating: at most "P1+P2+...+P8".
        let mut p = [0u8; 24];
        let mut n = 0;
        for k in 1..=8u8 {
            if c.pumps.contains(k) {
                if n > 0 {
                    p[n] = b'+';
                    n += 1;
                }
                p[n] = b'P';
                p[n + 1] = b'0' + k;
                n += 2;
            }
        }
        self.buf.extend_from_slice(b",\"pumps\":\"");
        self.buf.extend_from_slice(&p[..n]);
        self.buf.extend_from_slice(b"\"}");
        self.emit(Topic::Controller, c.seq, c.t)
    }

    fn write_setpoint(&mut self, s: &Setpoint) -> Result<(), RecordingError> {
        self.begin(Some(s.seq), s.t);
        let nums = [
            (0, "x_ref", s.x_ref),
            (2, "F_L_set", s.f_l_set),
            (3, "p_AC_set", s.p_ac_set),
            (4, "p_BD_set", s.p_bd_set),
            (5, "q_set", s.q_set),
            (6, "p_set", s.p_set),
        ];
        let mut bad: Vec<(usize, &'static str, f64)> = Vec::new();
        for (i, name, v) in nums {
            if let Some(v) = v {
                if v.is_finite() {
                    self.num(name, v);
                    self.clear(Topic::Setpoint, i, Some(s.seq));
                } else {
                    bad.push((i, name, v));
                }
            }
            if i == 0 {
                if let Some(ix) = s.index {
                    self.int("index", ix as u64);
                }
            }
        }
        if let Some(v) = s.valve_cmd {
            self.int("valve_cmd", (v != 0) as u64);
        }
        self.buf.push(b'}');
        for (i, name, v) in bad {
            self.fault(Topic::Setpoint, i, name, v, Some(s.seq), "field omitted");
        }
        self.emit(Topic::Setpoint, s.seq, s.t)
    }

    fn write_health(&mut self, h: &Health) -> Result<(), RecordingError> {
        let fields = [
            (0, "period_p50_us", h.period_p50_us),
            (1, "period_p99_us", h.period_p99_us),
            (2, "period_max_us", h.period_max_us),
        ];
        if !self.required_finite(Topic::Health, None, &fields) {
            return Ok(());
        }
        let logger_dropped: u64 = self.shared.dropped.iter().map(|d| d.load(Ordering::Relaxed)).sum();
        self.begin(None, h.t);
        self.num("period_p50_us", h.period_p50_us);
        self.num("period_p99_us", h.period_p99_us);
        self.num("period_max_us", h.period_max_us);
        self.int("overruns", h.overruns);
        self.int("dropped", h.dropped + logger_dropped);
        self.int("queue_depth", h.queue_depth);
        if let Some(n) = h.live_clients {
            self.int("live_clients", n);
        }
        if let Some(n) = h.live_dropped {
            self.int("live_dropped", n);
        }
        if let Some(cost) = &h.cost {
            // A stage that could not be timed (non-finite) is left out, not faked.
            for (name, v) in COST_FIELDS.iter().zip(cost.values()) {
                if v.is_finite() {
                    self.num(name, v);
                }
            }
        }
        self.buf.push(b'}');
        let n = self.counts[Topic::Health.index()];
        self.emit(Topic::Health, n, h.t)
    }

    fn write_valve_edge(&mut self, e: &ValveEdge) -> Result<(), RecordingError> {
        let Some(valve) = VALVES.get(usize::from(e.valve)) else {
            self.pending.push(
                Event::new(self.last_t, EventKind::Warning, "invalid_valve_edge")
                    .with("valve_index", u64::from(e.valve))
                    .with("action", "message dropped"),
            );
            return Ok(());
        };
        if !self.required_finite(Topic::ValveEdges, None, &[(3, "t_board", e.t_board)]) {
            return Ok(());
        }
        self.begin(None, e.t);
        self.text("valve", valve);
        self.int("state", u64::from(e.state != 0));
        self.int("board", u64::from(e.board));
        self.num("t_board", e.t_board);
        if let Some(seq) = e.command_seq {
            self.int("command_seq", seq);
        }
        if let Some(v) = e.t_sent.filter(|v| v.is_finite()) {
            self.num("t_sent", v);
        }
        self.buf.push(b'}');
        let n = self.counts[Topic::ValveEdges.index()];
        self.emit(Topic::ValveEdges, n, e.t)
    }

    fn write_event(&mut self, e: &Event) -> Result<(), RecordingError> {
        if !e.t.is_finite() {
            return Ok(());
        }
        self.before_write(e.t)?;
        self.write_event_raw(e)
    }

    fn write_event_raw(&mut self, e: &Event) -> Result<(), RecordingError> {
        self.begin(None, e.t);
        self.text("kind", e.kind.as_str());
        self.text("name", &e.name);
        self.buf.extend_from_slice(b",\"data\":");
        // A Map of serde_json Values cannot hold NaN, so this is always valid JSON.
        serde_json::to_writer(&mut self.buf, &e.data).map_err(|er| RecordingError::InvalidInput {
            file: self.final_path.clone(),
            detail: format!("event {:?}: data cannot be written as JSON: {er}", e.name),
        })?;
        self.buf.push(b'}');
        let n = self.counts[Topic::Events.index()];
        self.emit(Topic::Events, n, e.t)
    }
}

fn topic_of(m: &Message) -> Topic {
    match m {
        Message::Sensors(_) => Topic::Sensors,
        Message::Command(_) => Topic::Command,
        Message::Controller(_) => Topic::Controller,
        Message::Setpoint(_) => Topic::Setpoint,
        Message::Event(_) => Topic::Events,
        Message::Health(_) => Topic::Health,
        Message::ValveEdge(_) => Topic::ValveEdges,
    }
}

fn seq_of(m: &Message) -> Option<u64> {
    match m {
        Message::Sensors(s) => Some(s.seq),
        Message::Command(c) => Some(c.seq),
        Message::Controller(c) => Some(c.seq),
        Message::Setpoint(s) => Some(s.seq),
        _ => None,
    }
}

/// CPU time of the calling thread, from `/proc/thread-self/schedstat` (ns precision).
pub(crate) fn thread_cpu_time() -> Option<Duration> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}
