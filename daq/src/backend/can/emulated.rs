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
    now: Duration,
    out: Vec<Frame>,
    applied: [bool; VALVES],
    timeline: Vec<(u64, [bool; VALVES])>,
    index: u64,
    sending: bool,
    failed: Option<String>,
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
            now: Duration::ZERO,
            out: Vec::with_capacity(16),
            applied: [false; VALVES],
            timeline: Vec::new(),
            index: 0,
            sending: true,
            failed: None,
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

    /// Deliver pending frames to the emulator, let its time pass, send its answers,
    /// and drive the virtual rig's valves with its coil outputs.
    fn pump(&mut self) -> Result<bool, CanError> {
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
        self.now = Duration::from_secs_f64(scan.index as f64 * self.sim.capabilities().period);
        // The boards' time passes even when no command arrives (watchdog, phases).
        if self.pump().map_err(|e| self.fail(&e))? {
            self.sim.write_command(&self.applied)?;
        }
        Ok(())
    }

    fn write_command(&mut self, cmd: &[bool; VALVES]) -> Result<(), BackendError> {
        if let Some(m) = &self.failed {
            return Err(BackendError::Failed(m.clone()));
        }
        if self.sending {
            self.client.send_command(cmd).map_err(|e| self.fail(&e))?;
        }
        self.pump().map_err(|e| self.fail(&e))?;
        self.sim.write_command(&self.applied)?;
        self.client.poll().map_err(|e| self.fail(&e))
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
