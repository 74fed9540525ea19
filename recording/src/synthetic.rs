//! Deterministic synthetic runs, for tests, benchmarks and examples: all six topics
//! at 1 kHz, phases with data, metadata and attachments, without a simulator.
//! Messages are generated on the fly, so an hour costs no memory.

use super::messages::*;
use model::Channel;
use serde_json::json;

/// Every reserved channel name (17 sensors), in FORMAT.md's order.
pub fn channels() -> Vec<String> {
    Channel::ALL.iter().map(|c| c.name().to_string()).collect()
}

/// A synthetic run description.
#[derive(Clone, Debug)]
pub struct SyntheticRun {
    /// `run` metadata.
    pub metadata: RunMetadata,
    /// `rig.toml`, `experiment.toml`, `virtual-rig.toml`.
    pub attachments: Vec<Attachment>,
    /// Sensor channels.
    pub channels: Vec<String>,
    /// Ticks (1 kHz).
    pub ticks: u64,
    /// Seed of the pseudo-random values.
    pub seed: u64,
}

/// A run of `seconds` at 1 kHz starting at `start_unix_ns`.
pub fn run(seconds: f64, start_unix_ns: u64, seed: u64) -> SyntheticRun {
    SyntheticRun {
        metadata: RunMetadata {
            operator: "test operator".into(),
            started_utc: rfc3339_from_unix_ns(start_unix_ns),
            host: "bench-pc".into(),
            software: Software { name: "daq".into(), version: env!("CARGO_PKG_VERSION").into(), git: "0123abc".into() },
            backend: Backend::Sim,
            seed: Some(seed),
            experiment: "friction-map".into(),
            rig: "ufsc-deha".into(),
            extra: Default::default(),
        },
        attachments: vec![
            Attachment::toml("rig.toml", "[rig]\nname = \"ufsc-deha\"\n"),
            Attachment::toml("experiment.toml", "[experiment]\nname = \"friction-map\"\n"),
            Attachment::toml("virtual-rig.toml", "[truth]\nbulk_modulus = \"1.4 GPa\"\n"),
        ],
        channels: channels(),
        ticks: (seconds * 1000.0).round() as u64,
        seed,
    }
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Uniform in [0, 1) from (seed, tick, channel).
fn uniform(seed: u64, i: u64, k: u64) -> f64 {
    (mix(seed ^ mix(i.wrapping_mul(64).wrapping_add(k))) >> 11) as f64 / (1u64 << 53) as f64
}

impl SyntheticRun {
    /// `t` of tick `i`.
    pub fn t(i: u64) -> f64 {
        i as f64 * 0.001
    }

    /// Sensor values of tick `i`: smooth signals plus noise, quantised to 16 bits
    /// over a transmitter range, like the real bench.
    pub fn sensor_values(&self, i: u64) -> Vec<f64> {
        let t = Self::t(i);
        self.channels
            .iter()
            .enumerate()
            .map(|(k, name)| {
                let (range, base) = match Channel::from_name(name) {
                    Some(Channel::Position) => (0.5, 0.25 + 0.2 * (0.5 * t).sin()),
                    Some(Channel::LoadForce) => (20_000.0, 2_000.0 * (0.3 * t).cos()),
                    Some(Channel::FlowMeter) => (1e-3, 2e-4 + 1e-4 * (0.7 * t).sin().abs()),
                    Some(Channel::PumpSpeed) => (50.0, 25.0),
                    _ => (25e6, 5e6 + 2e6 * (0.2 * t + k as f64).sin()),
                };
                let noise = (uniform(self.seed, i, k as u64) - 0.5) * range * 1e-3;
                let step = range / 65536.0;
                ((base + noise) / step).round() * step
            })
            .collect()
    }

    /// Messages of tick `i`, in the order the loop pushes them.
    pub fn tick(&self, i: u64) -> Vec<Message> {
        let t = Self::t(i);
        let mut out = Vec::with_capacity(6);
        for e in self.events_at(i) {
            out.push(Message::Event(e));
        }
        out.push(Message::Sensors(Sensors::new(i, t, &self.sensor_values(i))));
        let phase = (i / 50) % 11;
        let mut valves = [0u8; 11];
        for (k, v) in valves.iter_mut().enumerate() {
            *v = (phase as usize + k).is_multiple_of(3) as u8;
        }
        // The command leaves 30–80 µs after its tick, as on a loaded machine.
        let t_sent = Some(t + 30e-6 + 50e-6 * uniform(self.seed, i, 60));
        out.push(Message::Command(Command {
            seq: i,
            t,
            valves,
            mode: if i < 10 { Mode::Idle } else { Mode::Run },
            t_sent,
        }));
        if i.is_multiple_of(50) && i > 0 {
            // An edge report of V_PA at every phase change, 0.1 ms after its tick.
            out.push(Message::ValveEdge(ValveEdge {
                t: t + 1e-4,
                valve: 0,
                state: valves[0],
                board: 0,
                t_board: 1234.5 + t,
                command_seq: Some(i),
                t_sent,
            }));
        }
        let x_ref = 0.25 + 0.2 * (0.5 * t).sin();
        out.push(Message::Controller(Controller {
            seq: i,
            t,
            x_ref,
            e: (uniform(self.seed, i, 40) - 0.5) * 1e-3,
            u1: 0.1 * (0.5 * t).cos(),
            index: ((i / 100) % 43) as u32,
            v_sel: 0.01 * (((i / 100) % 43) as f64 - 21.0),
            chamber_mode: ChamberMode::ALL[((i / 250) % 7) as usize],
            pumps: Pumps(((i / 500) % 8) as u8),
        }));
        out.push(Message::Setpoint(Setpoint {
            seq: i,
            t,
            x_ref: Some(x_ref),
            f_l_set: Some(1_000.0),
            p_ac_set: if (i / 5000).is_multiple_of(2) { Some(5e6) } else { None },
            p_bd_set: if (i / 5000).is_multiple_of(2) { Some(2.5e6) } else { None },
            valve_cmd: if i % 2000 < 1000 { Some(1) } else { Some(0) },
            ..Setpoint::default()
        }));
        if i % 1000 == 999 {
            out.push(Message::Health(Health {
                t,
                period_p50_us: 1000.0 + uniform(self.seed, i, 50),
                period_p99_us: 1010.5,
                period_max_us: 1100.25,
                overruns: i / 100_000,
                dropped: 0,
                queue_depth: i % 7,
                live_clients: None,
                live_dropped: None,
                cost: Some(TickCost {
                    wake_late: Spread { p50_us: 12.0, p99_us: 80.5, max_us: 310.0 },
                    work: Spread { p50_us: 40.0, p99_us: 95.0, max_us: 150.0 + uniform(self.seed, i, 70) },
                    stages: std::array::from_fn(|k| Spread {
                        p50_us: k as f64,
                        p99_us: 2.0 * k as f64,
                        max_us: 3.0 * k as f64,
                    }),
                }),
            }));
        }
        out
    }

    /// Events of tick `i`: run start/end, a friction phase every 5 s, notes.
    pub fn events_at(&self, i: u64) -> Vec<Event> {
        let t = Self::t(i);
        let mut ev = Vec::new();
        if i == 0 {
            ev.push(Event::new(t, EventKind::RunStart, "friction-map").with("operator", "test operator"));
        }
        if i % 5000 == 100 {
            let n = i / 5000;
            ev.push(Event {
                t,
                kind: EventKind::PhaseStart,
                name: format!("friction-{n}"),
                data: json!({
                    "experiment": "friction",
                    "direction": if n.is_multiple_of(2) { "+" } else { "-" },
                    "p_AC": 5e6 + n as f64 * 1e5,
                    "p_BD": 2.5e6,
                })
                .as_object()
                .cloned()
                .unwrap_or_default(),
            });
        }
        if i % 5000 == 4000 {
            ev.push(Event::new(t, EventKind::PhaseEnd, format!("friction-{}", i / 5000)));
        }
        if i % 7000 == 3500 {
            ev.push(
                Event::new(t, EventKind::Note, "checkpoint").with("nested", json!({"a": [1, 2.5, "x"], "b": null})),
            );
        }
        if i + 1 == self.ticks {
            ev.push(Event::new(t, EventKind::RunEnd, "friction-map"));
        }
        ev
    }

    /// Every message of the run, generated lazily.
    pub fn messages(&self) -> impl Iterator<Item = Message> + '_ {
        (0..self.ticks).flat_map(move |i| self.tick(i))
    }
}
