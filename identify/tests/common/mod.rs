//! Test-recording generator: simulates the model's identification benches
//! (model::circuits) with KNOWN parameters, adds realistic sensor behaviour
//! (first-order response, white noise, 16-bit quantisation over the transmitter
//! range) and writes FORMAT.md recordings with phase events, as any acquisition
//! program would. The truth is attached as `virtual-rig.toml` (which the tool must
//! never read: it holds garbage here, so reading it would fail loudly); the rig
//! file the tool reads is the documented UFSC rig.
#![allow(dead_code)]

use model::rig::Rig;
use recording::{
    rfc3339_from_unix_ns, Attachment, Backend, Command, Event, EventKind, Mode, RecordingWriter, RunMetadata, Sensors,
    Setpoint, Software,
};
use serde_json::{Map, Value};
use std::path::Path;

/// The documented rig file's text (areas, valve geometry, fluid for the tool).
pub fn rig_text() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../rigs/ufsc-deha.toml")).unwrap()
}

/// splitmix64 + Box–Muller: deterministic Gaussian noise per seed.
pub struct Rng(u64, Option<f64>);
impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03, None)
    }
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    pub fn normal(&mut self) -> f64 {
        if let Some(v) = self.1.take() {
            return v;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let a = 2.0 * std::f64::consts::PI * u2;
        self.1 = Some(r * a.sin());
        r * a.cos()
    }
}

/// Sensor model of one channel.
#[derive(Clone, Copy, Debug)]
pub struct SensorModel {
    /// First-order response time [s] (0 = none).
    pub tau: f64,
    /// White noise σ (SI).
    pub sigma: f64,
    /// Transmitter range (16-bit quantisation over it).
    pub range: (f64, f64),
}

pub const PRESSURE: SensorModel = SensorModel { tau: 1e-3, sigma: 0.05e5, range: (0.0, 250e5) };
pub const POSITION: SensorModel = SensorModel { tau: 0.0, sigma: 2e-6, range: (0.0, 0.2) };
pub const FLOW: SensorModel = SensorModel { tau: 0.05, sigma: 0.02 / 60_000.0, range: (0.0, 20.0 / 60_000.0) };

/// Noise-free samples at 1 kHz (already through the transmitter response), plus
/// per-tick commands, set points and events: what the bench produced.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    pub channels: Vec<String>,
    pub models: Vec<SensorModel>,
    /// Per tick: channel values (true physical values before the sensor model).
    pub values: Vec<Vec<f64>>,
    pub commands: Vec<[u8; 11]>,
    pub setpoints: Vec<Setpoint>,
    /// (tick, event).
    pub events: Vec<(usize, Event)>,
}

impl Trace {
    pub fn new(channels: &[&str], models: &[SensorModel]) -> Trace {
        Trace {
            channels: channels.iter().map(|s| s.to_string()).collect(),
            models: models.to_vec(),
            ..Default::default()
        }
    }
    pub fn len(&self) -> usize {
        self.values.len()
    }
    pub fn t(&self) -> f64 {
        self.values.len() as f64 * 1e-3
    }
    pub fn push(&mut self, v: Vec<f64>, cmd: [u8; 11], sp: Setpoint) {
        self.values.push(v);
        self.commands.push(cmd);
        self.setpoints.push(sp);
    }
    pub fn phase_start(&mut self, name: &str, data: Value) {
        let t = self.len() as f64 * 1e-3;
        let data: Map<String, Value> = data.as_object().cloned().unwrap_or_default();
        self.events.push((self.len(), Event { t, kind: EventKind::PhaseStart, name: name.into(), data }));
    }
    pub fn phase_end(&mut self, name: &str) {
        let k = self.len().saturating_sub(1);
        self.events.push((k, Event::new(k as f64 * 1e-3, EventKind::PhaseEnd, name)));
    }

    /// Sensor readings with noise of `seed` (response, noise, quantisation).
    pub fn measured(&self, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = Rng::new(seed);
        let mut state: Vec<Option<f64>> = vec![None; self.channels.len()];
        self.values
            .iter()
            .map(|row| {
                row.iter()
                    .enumerate()
                    .map(|(k, &v)| {
                        let m = self.models[k];
                        let y = match state[k] {
                            Some(prev) if m.tau > 0.0 => prev + (1.0 - (-1e-3 / m.tau).exp()) * (v - prev),
                            _ => v,
                        };
                        state[k] = Some(y);
                        let step = (m.range.1 - m.range.0) / 65536.0;
                        let noisy = (y + m.sigma * rng.normal()).clamp(m.range.0, m.range.1);
                        m.range.0 + ((noisy - m.range.0) / step).round() * step
                    })
                    .collect()
            })
            .collect()
    }

    /// Writes the recording (sensors with noise `seed`, command, set point, events).
    pub fn write(&self, path: &Path, seed: u64, experiment: &str, transform: impl Fn(usize, &mut Vec<f64>)) {
        let meta = RunMetadata {
            operator: "test".into(),
            started_utc: rfc3339_from_unix_ns(1_700_000_000_000_000_000),
            host: "test".into(),
            software: Software { name: "identify-tests".into(), version: "0".into(), git: "none".into() },
            backend: Backend::Sim,
            seed: Some(seed),
            experiment: experiment.into(),
            rig: "ufsc-deha".into(),
            extra: Default::default(),
        };
        let att =
            [Attachment::toml("rig.toml", rig_text()), Attachment::toml("virtual-rig.toml", "this is not TOML = = [")];
        let mut w = RecordingWriter::create(path, &meta, &att, &self.channels).unwrap();
        let push = |w: &mut RecordingWriter, m: recording::Message| {
            w.push_waiting(m);
        };
        let meas = self.measured(seed);
        let mut ev = 0;
        push(&mut w, Event::new(0.0, EventKind::RunStart, experiment).into());
        for (i, row) in meas.into_iter().enumerate() {
            let t = i as f64 * 1e-3;
            while ev < self.events.len() && self.events[ev].0 == i && self.events[ev].1.kind == EventKind::PhaseStart {
                push(&mut w, self.events[ev].1.clone().into());
                ev += 1;
            }
            let mut row = row;
            transform(i, &mut row);
            push(&mut w, Sensors::new(i as u64, t, &row).into());
            push(&mut w, Command { seq: i as u64, t, valves: self.commands[i], mode: Mode::Run, t_sent: None }.into());
            push(&mut w, Setpoint { seq: i as u64, t, ..self.setpoints[i] }.into());
            while ev < self.events.len() && self.events[ev].0 == i {
                push(&mut w, self.events[ev].1.clone().into());
                ev += 1;
            }
        }
        push(&mut w, Event::new(self.t(), EventKind::RunEnd, experiment).into());
        w.finish().unwrap();
    }
}

/// A second, clearly different truth: friction, valves, pumps all changed.
pub fn truth_b() -> Rig {
    let mut r = model::rig::reference::ufsc();
    let p = &mut r.friction.positive;
    (p.f_s, p.f_c, p.v_s, p.sigma2) = (620.0, 350.0, 0.03, 2600.0);
    let n = &mut r.friction.negative;
    (n.f_s, n.f_c, n.v_s, n.sigma2) = (900.0, 200.0, 0.08, 1200.0);
    for v in r.valves.iter_mut() {
        v.c_d12 *= 1.08;
        v.c_d21 *= 0.9;
        v.t_sod *= 1.3;
        v.t_scd *= 0.8;
        v.omega_on *= 0.8;
        v.omega_off *= 1.2;
    }
    r.pump.pumps[0].displacement = 2.42e-6;
    r.pump.pumps[1].displacement = 4.1e-6;
    r.pump.pumps[0].leakage = model::rig::PumpLeakage::Laminar(4.0e-13);
    r.pump.pumps[1].leakage = model::rig::PumpLeakage::Laminar(6.0e-13);
    r
}

/// UFSC truth with the virtual rig's assumed pump leakage (η_v ≈ 0.9 at 100 bar for P1).
pub fn truth_a() -> Rig {
    let mut r = model::rig::reference::ufsc();
    r.pump.pumps[0].leakage = model::rig::PumpLeakage::Laminar(2.5e-13);
    r.pump.pumps[1].leakage = model::rig::PumpLeakage::Laminar(3.0e-13);
    r
}

/// Runs the `identify` binary's library entry on a file (for accuracy tests).
pub fn dataset(path: &Path) -> identify::input::Dataset {
    identify::input::Dataset::open(path, None).unwrap()
}

/// Speeds of the friction map [m/s], both directions.
pub const FRICTION_SPEEDS: [f64; 12] = [0.003, 0.005, 0.008, 0.012, 0.018, 0.025, 0.035, 0.05, 0.07, 0.1, 0.14, 0.2];

/// Friction map: for each speed and direction a fresh friction bench (rod at rest in
/// mid-stroke) gets source pressures that give that steady velocity through supply
/// restrictions sized to make the velocity flow-limited (stable on the falling
/// Stribeck branch). Each window starts at the set-point change, so it holds the
/// start-up transient; 50 ms of rest separate the windows.
pub fn friction_trace(truth: &Rig) -> Trace {
    use model::circuits::friction_bench::{FrictionBench, FrictionBenchSetup};
    use model::components::lugre::steady_state_force;
    let ch = ["p_A", "p_B", "p_C", "p_D", "x"];
    let mut tr = Trace::new(&ch, &[PRESSURE, PRESSURE, PRESSURE, PRESSURE, POSITION]);
    let a = truth.cylinder.areas;
    let (a_f, a_b) = (a[0] + a[2], a[1] + a[3]);
    let s3: f64 = a.iter().map(|x| x.powi(3)).sum();
    let p0 = 20e5;
    for (w, &speed) in FRICTION_SPEEDS.iter().flat_map(|s| [s, s]).enumerate() {
        let dir = if w % 2 == 0 { 1.0 } else { -1.0 };
        let v = dir * speed;
        // Restriction drop ≈ 4 bar on A at this speed.
        let k = a[0] * speed / 4e5f64.sqrt();
        let f = steady_state_force(&truth.friction, v);
        let (p_ac, p_bd) = if dir > 0.0 {
            ((f + a_b * p0 + s3 * (v / k).powi(2)) / a_f, p0)
        } else {
            (p0, (a_f * p0 + s3 * (v / k).powi(2) - f) / a_b)
        };
        let x0 = 0.1 - dir * 0.03;
        let mut b = FrictionBench::new(truth, FrictionBenchSetup { supply_k: k }, x0, p0, Default::default());
        let row = |b: &FrictionBench| {
            let s = b.state();
            vec![s.p_chambers[0], s.p_chambers[1], s.p_chambers[2], s.p_chambers[3], s.x]
        };
        let sp0 = Setpoint { p_ac_set: Some(p0), p_bd_set: Some(p0 * a_f / a_b), ..Default::default() };
        b.set_pressures(p0, p0 * a_f / a_b);
        for _ in 0..50 {
            let t = b.integ.t + 1e-3;
            b.advance(t).unwrap();
            tr.push(row(&b), [0; 11], sp0);
        }
        let dur = (0.06 / speed).clamp(0.35, 0.8);
        tr.phase_start(
            "friction",
            serde_json::json!({"experiment": "friction", "direction": if dir > 0.0 { "+" } else { "-" }, "p_AC": p_ac, "p_BD": p_bd}),
        );
        b.set_pressures(p_ac, p_bd);
        let sp = Setpoint { p_ac_set: Some(p_ac), p_bd_set: Some(p_bd), ..Default::default() };
        let n = (dur * 1000.0) as usize;
        for _ in 0..n {
            let t = b.integ.t + 1e-3;
            b.advance(t).unwrap();
            tr.push(row(&b), [0; 11], sp);
        }
        tr.phase_end("friction");
    }
    tr
}

/// Flows of the flow-coefficient windows [m³/s] (4..16 L/min).
pub const FLOWS: [f64; 5] = [4.0 / 60_000.0, 7.0 / 60_000.0, 10.0 / 60_000.0, 13.0 / 60_000.0, 16.0 / 60_000.0];

/// Flow-coefficient bench: per valve and direction, the flow stepped through
/// [`FLOWS`]; each step is a window of 0.6 s starting at the set-point change.
pub fn flow_trace(truth: &Rig, valves: &[model::rig::Valve]) -> Trace {
    use model::circuits::flow_bench::{FlowBench, FlowBenchSetup};
    let ch = ["p_v1", "p_v2", "q_m"];
    let mut tr = Trace::new(&ch, &[PRESSURE, PRESSURE, FLOW]);
    let setup = FlowBenchSetup { port_volume: 1e-5, return_k: 2e-6, tank_pressure: 0.0 };
    for &v in valves {
        for forward in [true, false] {
            let mut b = FlowBench::new(truth, v, forward, setup, Default::default());
            let mut cmd = [0u8; 11];
            cmd[v.index()] = u8::from(!truth.valve(v).normally_open);
            let row = |b: &FlowBench| {
                let s = b.state();
                vec![s.p_v1, s.p_v2, s.q_set.abs()]
            };
            for _ in 0..100 {
                let t = b.integ.t + 1e-3;
                b.advance(t).unwrap();
                tr.push(row(&b), cmd, Setpoint { q_set: Some(0.0), ..Default::default() });
            }
            for &q in &FLOWS {
                tr.phase_start(
                    "flow-coefficient",
                    serde_json::json!({"experiment": "flow-coefficient", "valve": v.name(), "direction": if forward { "12" } else { "21" }}),
                );
                b.set_flow(q);
                for _ in 0..600 {
                    let t = b.integ.t + 1e-3;
                    b.advance(t).unwrap();
                    tr.push(row(&b), cmd, Setpoint { q_set: Some(q), ..Default::default() });
                }
                tr.phase_end("flow-coefficient");
            }
        }
    }
    tr
}

/// Pump-leakage pressures [Pa].
pub const LEAK_PRESSURES: [f64; 6] = [10e5, 30e5, 50e5, 70e5, 90e5, 110e5];

/// Pump-leakage bench: per pump the pressure setting stepped through
/// [`LEAK_PRESSURES`], one window of 0.8 s per step.
pub fn leakage_trace(truth: &Rig, pumps: &[usize], nominal: &Rig) -> Trace {
    use model::circuits::leakage_bench::{LeakageBench, LeakageBenchSetup};
    let ch = ["p_1", "p_2", "p_3", "p_T", "q_m"];
    let mut tr = Trace::new(&ch, &[PRESSURE, PRESSURE, PRESSURE, PRESSURE, FLOW]);
    let setup = LeakageBenchSetup { volume: 2e-5, valve_gain: 1e-9, tank_pressure: 0.0 };
    for &i in pumps {
        let mut b = LeakageBench::new(truth, i, setup, LEAK_PRESSURES[0], Default::default());
        let mut cmd = [0u8; 11];
        cmd[8 + i] = 1;
        let row = |b: &LeakageBench| {
            let mut r = vec![0.0, 0.0, 0.0, 0.0, b.delivered_flow()];
            r[i] = b.outlet_pressure();
            r
        };
        for _ in 0..200 {
            let t = b.integ.t + 1e-3;
            b.advance(t).unwrap();
            tr.push(row(&b), cmd, Setpoint { p_set: Some(LEAK_PRESSURES[0]), ..Default::default() });
        }
        for &p in &LEAK_PRESSURES {
            tr.phase_start(
                "pump-leakage",
                serde_json::json!({"experiment": "pump-leakage", "pump": i + 1, "speed": truth.pump.speed,
                    "D_nominal": nominal.pump.pumps[i].displacement, "p_set": p}),
            );
            b.set_pressure(p);
            for _ in 0..800 {
                let t = b.integ.t + 1e-3;
                b.advance(t).unwrap();
                tr.push(row(&b), cmd, Setpoint { p_set: Some(p), ..Default::default() });
            }
            tr.phase_end("pump-leakage");
        }
    }
    tr
}

/// Pressure transmitter whose response is already applied (fine-step simulation).
pub const PRESSURE_FILTERED: SensorModel = SensorModel { tau: 0.0, sigma: 0.05e5, range: (0.0, 250e5) };

/// Crossing times of the noise-free transmitter signal for one edge, at fine
/// resolution: (energise, delay, motion).
pub type TrueEdge = (bool, f64, f64);

/// Valve-timing bench: per valve a settled bench, then `cycles` energise /
/// de-energise pairs, all in one window. Integrates in 20 µs steps with the
/// transmitter's 1 ms first-order response applied exactly at that resolution; the
/// true crossing times come from that noise-free signal. Returns the trace and the
/// true edges per valve.
pub fn timing_trace(truth: &Rig, valves: &[model::rig::Valve], cycles: usize) -> (Trace, Vec<Vec<TrueEdge>>) {
    use model::circuits::timing_bench::{TimingBench, TimingBenchSetup};
    use model::rig::ReliefParams;
    let mut tr = Trace::new(&["p_v1"], &[PRESSURE_FILTERED]);
    let q = 0.7 * 20.0 / 60_000.0;
    let setup =
        TimingBenchSetup { volume: 5e-5, flow: q, bypass: ReliefParams { p_set: 40e5, k: 1e-9 }, tank_pressure: 0.0 };
    let sub = 50;
    let dtf = 1e-3 / sub as f64;
    let a = 1.0 - (-dtf / 1e-3f64).exp();
    let mut all = Vec::new();
    for &v in valves {
        let mut b = TimingBench::new(truth, v, setup, Default::default());
        let half = if v.is_pump_valve() { 0.35 } else { 0.12 };
        b.advance(0.3).unwrap();
        let mut y = b.p_v1();
        let mut fine: Vec<(f64, f64)> = Vec::new();
        let mut cmd = [0u8; 11];
        let mut edges_at = Vec::new();
        let tick = |b: &mut TimingBench, tr: &mut Trace, cmd: [u8; 11], y: &mut f64, fine: &mut Vec<(f64, f64)>| {
            tr.push(vec![*y], cmd, Setpoint { valve_cmd: Some(cmd[v.index()]), ..Default::default() });
            for _ in 0..sub {
                let t = b.time() + dtf;
                b.advance(t).unwrap();
                *y += a * (b.p_v1() - *y);
                fine.push((tr.t() - 1e-3 + (fine.len() % sub + 1) as f64 * dtf, *y));
            }
        };
        for _ in 0..100 {
            tick(&mut b, &mut tr, cmd, &mut y, &mut fine);
        }
        tr.phase_start(
            "valve-timing",
            serde_json::json!({"experiment": "valve-timing", "valve": v.name(), "pressure": "p_v1"}),
        );
        for _ in 0..50 {
            tick(&mut b, &mut tr, cmd, &mut y, &mut fine);
        }
        for _ in 0..cycles {
            for en in [true, false] {
                b.command(en);
                cmd[v.index()] = u8::from(en);
                edges_at.push((tr.t(), fine.len(), en));
                for _ in 0..(half * 1000.0) as usize {
                    tick(&mut b, &mut tr, cmd, &mut y, &mut fine);
                }
            }
        }
        tr.phase_end("valve-timing");
        // True crossings on the fine, noise-free transmitter signal.
        let mut truth_edges = Vec::new();
        for (m, &(te, k, en)) in edges_at.iter().enumerate() {
            let end = edges_at.get(m + 1).map(|e| e.1).unwrap_or(fine.len());
            let before = fine[k - 1].1;
            let after = fine[end - 1].1;
            let d = after - before;
            let cross = |lev: f64| {
                let j = (k..end).find(|&j| (fine[j].1 - lev) * d.signum() >= 0.0).unwrap();
                let (t0, y0, t1, y1) = (fine[j - 1].0, fine[j - 1].1, fine[j].0, fine[j].1);
                t0 + (lev - y0) / (y1 - y0) * (t1 - t0)
            };
            let (t10, t90) = (cross(before + 0.1 * d), cross(before + 0.9 * d));
            truth_edges.push((en, t10 - te, t90 - t10));
        }
        all.push(truth_edges);
    }
    (tr, all)
}
