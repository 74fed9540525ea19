//! [`CanSimBackend`]: the sim backend behind the booster boards, its valves driven
//! through the real CAN protocol and the board emulator (see the parent module).

use super::{BoosterClient, BoosterSettings, CanError};
use crate::backend::sim::SimBackend;
use crate::backend::{Apparatus, Backend, BackendError, Capabilities, Configuration, Health, Plant, Scan};
use booster::bus::{socket_pair, CanSocket};
use booster::emulator::Emulator;
use booster::protocol::VALVES;
use booster::{CanBus, Frame};
use std::time::Duration;

/// The sim backend with its valves driven through the CAN path (see the module docs):
/// the CAN path end to end in daq's tests, with faults injected into the boards.
pub struct CanSimBackend {
    sim: SimBackend,
    client: BoosterClient<CanSocket>,
    board_side: CanSocket,
    emulator: Emulator,
    /// The boards' time (true time, not their clocks) [s], and as the emulator takes it.
    now_s: f64,
    now: Duration,
    out: Vec<Frame>,
    applied: [bool; VALVES],
    timeline: Vec<(u64, [bool; VALVES])>,
    index: u64,
    sending: bool,
    failed: Option<String>,
    /// The latest command's send time [s]: commands leave in order.
    last_sent: f64,
}

/// The longest a command frame takes from `t_sent` to the boards on the emulated bus
/// [s]: its wire time at 1 Mbit/s with the most stuff bits (76 + 19 bits), after
/// waiting for a status frame already on the wire (135 bits).
pub const BUS_DELAY_MAX: f64 = (76.0 + 19.0 + 135.0) * 1e-6;

/// The emulated bus's delay for the command of tick `k` [s]: the frame's wire time
/// with 0–19 stuff bits, and in one tick of five a wait of 0–135 bits behind a frame
/// already on the wire; deterministic (a hash of `k`), so runs repeat.
pub fn bus_delay(k: u64) -> f64 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    let stuffing = (z % 20) as f64;
    let wait = if (z >> 8).is_multiple_of(5) { ((z >> 16) % 136) as f64 } else { 0.0 };
    (super::MIN_COMMAND_TRANSFER * 1e6 + stuffing + wait) * 1e-6
}

impl CanSimBackend {
    /// `sim` behind freshly powered boards.
    pub fn new(sim: SimBackend, settings: BoosterSettings) -> std::io::Result<CanSimBackend> {
        Self::with_emulator(sim, settings, Emulator::bench())
    }

    /// `sim` behind the given emulator (faults may be injected before the handshake).
    /// A handshake failure (no answer, configuration mismatch) does not fail here: the
    /// first `read_scan` reports it, so the run records it as a trip.
    pub fn with_emulator(
        sim: SimBackend,
        settings: BoosterSettings,
        emulator: Emulator,
    ) -> std::io::Result<CanSimBackend> {
        let (daemon, board_side) = socket_pair()?;
        let mut b = CanSimBackend {
            sim,
            client: BoosterClient::new(daemon, settings),
            board_side,
            emulator,
            now_s: 0.0,
            now: Duration::ZERO,
            out: Vec::with_capacity(16),
            applied: [false; VALVES],
            timeline: Vec::new(),
            index: 0,
            sending: true,
            failed: None,
            last_sent: 0.0,
        };
        if let Err(e) = b.handshake() {
            b.failed = Some(e.to_string());
        }
        Ok(b)
    }

    fn handshake(&mut self) -> Result<(), CanError> {
        self.client.begin()?;
        // Each round: the boards answer what arrived, the client advances a stage.
        for _ in 0..4 {
            self.pump()?;
            if self.client.poll_start()? {
                return Ok(());
            }
        }
        Err(self.client.no_answer(Duration::ZERO))
    }

    /// Deliver pending frames to the emulator at `now` [s] (the boards' true time,
    /// never going back), let its time pass and send its answers; true if the coil
    /// outputs changed ([`CanSimBackend::drive_plant`] passes them on).
    fn pump_at(&mut self, now: f64) -> Result<bool, CanError> {
        self.now_s = self.now_s.max(now);
        self.now = self.now.max(Duration::from_secs_f64(self.now_s.max(0.0)));
        while let Some(f) = self.board_side.recv_timeout(Duration::ZERO)? {
            self.emulator.handle_frame(&f, self.now, &mut self.out);
        }
        self.emulator.tick(self.now, &mut self.out);
        for f in self.out.drain(..) {
            self.board_side.send(&f)?;
        }
        let v = self.emulator.valves();
        let changed = v != self.applied;
        if changed || self.timeline.is_empty() {
            self.timeline.push((self.index, v));
        }
        self.applied = v;
        Ok(changed)
    }

    fn pump(&mut self) -> Result<bool, CanError> {
        self.pump_at(self.now_s)
    }

    /// The coils switched at the emulator's `now`: the plant sees it then.
    fn drive_plant(&mut self, changed: bool) -> Result<(), BackendError> {
        if changed {
            self.sim.write_command(&self.applied, self.now_s)?;
        }
        Ok(())
    }

    /// The emulated boards (fault injection, inspection).
    pub fn emulator_mut(&mut self) -> &mut Emulator {
        &mut self.emulator
    }

    /// The emulated boards.
    pub fn emulator(&self) -> &Emulator {
        &self.emulator
    }

    /// The virtual rig behind the boards.
    pub fn sim(&self) -> &SimBackend {
        &self.sim
    }

    /// The virtual rig, mutable (its fault hooks).
    pub fn sim_mut(&mut self) -> &mut SimBackend {
        &mut self.sim
    }

    /// The valves the emulator applied to the virtual rig: `(scan index, valves)` at
    /// every change (and at the first tick).
    pub fn timeline(&self) -> &[(u64, [bool; VALVES])] {
        &self.timeline
    }

    /// Stop sending command frames, as a stalled or killed daemon would; the boards'
    /// watchdogs then switch the valves off in the virtual rig's time.
    pub fn stop_sending(&mut self) {
        self.sending = false;
    }

    fn fail(&mut self, e: &CanError) -> BackendError {
        let m = e.to_string();
        self.failed = Some(m.clone());
        BackendError::Failed(m)
    }
}

impl Backend for CanSimBackend {
    fn capabilities(&self) -> &Capabilities {
        self.sim.capabilities()
    }

    fn read_scan(&mut self, scan: &mut Scan) -> Result<(), BackendError> {
        if let Some(m) = &self.failed {
            return Err(BackendError::Failed(m.clone()));
        }
        self.sim.read_scan(scan)?;
        self.index = scan.index;
        // The boards' time passes even when no command arrives (watchdog, phases).
        let t = scan.index as f64 * self.sim.capabilities().period;
        let changed = self.pump_at(t).map_err(|e| self.fail(&e))?;
        self.drive_plant(changed)
    }

    fn write_command(&mut self, cmd: &[bool; VALVES], at: f64) -> Result<f64, BackendError> {
        if let Some(m) = &self.failed {
            return Err(BackendError::Failed(m.clone()));
        }
        let scan_t = self.index as f64 * self.sim.capabilities().period;
        let t_sent = at.max(scan_t).max(self.last_sent);
        self.last_sent = t_sent;
        if self.sending {
            self.client.send_command(cmd, self.index, || t_sent).map_err(|e| self.fail(&e))?;
        }
        // The frame reaches the boards after its time on the bus.
        let changed = self.pump_at(t_sent + bus_delay(self.index)).map_err(|e| self.fail(&e))?;
        self.drive_plant(changed)?;
        self.client.poll().map_err(|e| self.fail(&e))?;
        Ok(t_sent)
    }

    fn next_edge(&mut self) -> Option<recording::ValveEdge> {
        self.client.next_edge()
    }

    fn flush_edges(&mut self) {
        self.client.flush_edges();
    }

    fn edges_dropped(&self) -> u64 {
        self.client.edges_dropped()
    }

    fn health(&self) -> Health {
        match &self.failed {
            Some(m) => Health::Failed(m.clone()),
            None => self.sim.health(),
        }
    }
}

/// The virtual rig's apparatus (load, bench configuration) passes straight through:
/// only the valves take the CAN path.
impl Plant for CanSimBackend {
    fn configure(&mut self, c: Configuration) -> Result<(), BackendError> {
        Plant::configure(&mut self.sim, c)
    }

    fn set_apparatus(&mut self, a: &Apparatus) {
        Plant::set_apparatus(&mut self.sim, a)
    }
}
