//! The DEHA bench (MODEL.md §1): digital pump (three pumps, each with its
//! normally-open pump valve to tank, relief valve and check valve into the pump line
//! S), the eight LCU seat valves, four anti-cavitation check valves, the four-chamber
//! cylinder with internal leakage, and the rod.
//!
//! Nodes: A, B, C, D (chambers), P1, P2, P3 (pump outlets), S (pump line).
//! Boundaries: tank (p_T) and suction (p_T or atmosphere).

use crate::channel::Channel;
use crate::components::node::Volume;
use crate::components::rod::{Rod, StopState};
use crate::components::seat_valve::SeatValve;
use crate::energy::Energy;
use crate::network::{ElementKind, Network, Port, RodCoupling};
use crate::rig::{Chamber, Imperfections, PumpSuction, Rig, Valve};
use crate::solver::{Integrator, SolverError, SolverOptions};

/// Snapshot of the bench's physical state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DehaState {
    /// Time [s].
    pub t: f64,
    /// Rod position [m].
    pub x: f64,
    /// Rod velocity [m/s].
    pub v: f64,
    /// Chamber pressures A..D [Pa].
    pub p_chambers: [f64; 4],
    /// Pump outlet pressures [Pa].
    pub p_pumps: [f64; 3],
    /// Pump-line pressure [Pa].
    pub p_line: f64,
    /// Reservoir pressure [Pa].
    pub p_tank: f64,
    /// Hydraulic force F_h [N].
    pub f_h: f64,
    /// External load [N].
    pub f_load: f64,
    /// Rod held at an end stop.
    pub at_stop: bool,
    /// A node is held at the vapour pressure.
    pub cavitating: bool,
}

impl DehaState {
    /// The value a reserved sensor channel of the DEHA reads; `None` for the
    /// channels of the identification benches (`q_m`, `p_v1`, …) and the load cylinder.
    pub fn channel(&self, channel: Channel) -> Option<f64> {
        Some(match channel {
            Channel::Position => self.x,
            Channel::ChamberA => self.p_chambers[0],
            Channel::ChamberB => self.p_chambers[1],
            Channel::ChamberC => self.p_chambers[2],
            Channel::ChamberD => self.p_chambers[3],
            Channel::PumpOutlet1 => self.p_pumps[0],
            Channel::PumpOutlet2 => self.p_pumps[1],
            Channel::PumpOutlet3 => self.p_pumps[2],
            Channel::PumpLine => self.p_line,
            Channel::Tank => self.p_tank,
            Channel::LoadForce => self.f_load,
            _ => return None,
        })
    }
}

/// The simulated DEHA bench: network plus integrator.
#[derive(Debug, Clone)]
pub struct DehaBench {
    /// The network (public for tests and reports).
    pub net: Network,
    /// The integrator.
    pub integ: Integrator,
    tank: usize,
    suction: usize,
    suction_follows_tank: bool,
    pump_elements: [usize; 3],
}

/// Node indices of the DEHA network.
pub mod nodes {
    /// Chamber A.
    pub const A: usize = 0;
    /// Chamber B.
    pub const B: usize = 1;
    /// Chamber C.
    pub const C: usize = 2;
    /// Chamber D.
    pub const D: usize = 3;
    /// Pump outlets P1..P3.
    pub const PUMP: [usize; 3] = [4, 5, 6];
    /// Pump line S.
    pub const S: usize = 7;
}

impl DehaBench {
    /// Bench at rest with the rod at `x0`, all valves de-energised, and the chamber
    /// pressures in equilibrium with the initial load `f_load` (locked cylinder).
    pub fn new(rig: &Rig, x0: f64, f_load: f64, opts: SolverOptions) -> DehaBench {
        Self::with_imperfections(rig, &Imperfections::default(), x0, f_load, opts)
    }

    /// As [`DehaBench::new`], the plant with a virtual rig's imperfections
    /// ([`Imperfections`]): entrained air in every node, ripple on the three pumps,
    /// friction drift on the rod, backlash on every seat valve that has one.
    pub fn with_imperfections(rig: &Rig, imp: &Imperfections, x0: f64, f_load: f64, opts: SolverOptions) -> DehaBench {
        let mut net = Network::new(rig.fluid.clone());
        let cyl = &rig.cylinder;
        for ch in Chamber::ALL {
            let i = ch as usize;
            net.add_node(
                ch.name(),
                Volume::Chamber {
                    dead: cyl.dead_volumes[i],
                    area: cyl.areas[i],
                    stroke: cyl.stroke,
                    grows: ch.grows_forward(),
                },
            );
        }
        for i in 0..3 {
            net.add_node(&format!("P{}", i + 1), Volume::Fixed(rig.volumes.pump_outlet));
        }
        net.add_node("S", Volume::Fixed(rig.volumes.pump_line));
        let tank = net.add_boundary("tank", rig.tank_pressure);
        let suction = net.add_boundary("suction", rig.suction_pressure());
        let (Port::Boundary(tank_b), Port::Boundary(suction_b)) = (tank, suction) else { unreachable!() };
        let node = Port::Node;
        let s_line = node(nodes::S);
        let chamber = |c: Chamber| node(c as usize);

        // Seat valves first, in Valve::ALL order, so valve index == Valve::index().
        for v in Valve::ALL {
            let sv = SeatValve::at_rest(*rig.valve(v), false, 0.0);
            let (p1, p2) = match v.lcu_chamber() {
                Some((c, true)) => (s_line, chamber(c)),
                Some((c, false)) => (chamber(c), tank),
                None => (node(nodes::PUMP[v.index() - Valve::P1.index()]), tank),
            };
            net.add_seat_valve(v.name(), p1, p2, sv);
        }
        let mut pump_elements = [0; 3];
        for (i, p) in rig.pump.pumps.iter().enumerate().take(3) {
            let out = node(nodes::PUMP[i]);
            pump_elements[i] = net.add_element(
                &format!("pump {}", i + 1),
                out,
                suction,
                ElementKind::Pump { displacement: p.displacement, leakage: p.leakage.clone() },
            );
            net.add_element(&format!("relief {}", i + 1), out, tank, ElementKind::Relief { params: rig.relief });
        }
        for (k, (a, b)) in
            [(Chamber::A, Chamber::B), (Chamber::B, Chamber::C), (Chamber::C, Chamber::D)].iter().enumerate()
        {
            net.add_element(
                &format!("leak {}{}", a.name(), b.name()),
                chamber(*a),
                chamber(*b),
                ElementKind::Laminar { c: cyl.leakage[k] },
            );
        }
        net.set_rod(RodCoupling {
            rod: Rod { mass: rig.mass, stroke: cyl.stroke, friction: rig.friction },
            chambers: Chamber::ALL
                .iter()
                .map(|&c| (c as usize, cyl.area(c), if c.grows_forward() { 1.0 } else { -1.0 }))
                .collect(),
        });
        // Check valves last: dynamic ones add states after the rod.
        for c in Chamber::ALL {
            net.add_element(
                &format!("anti-cavitation {}", c.name()),
                tank,
                chamber(c),
                ElementKind::Check { params: rig.anticavitation_check, state: None },
            );
        }
        for i in 0..3 {
            net.add_element(
                &format!("check {}", i + 1),
                node(nodes::PUMP[i]),
                s_line,
                ElementKind::Check { params: rig.pump_check, state: None },
            );
        }
        net.pump_speed = rig.pump.speed;
        net.load_force = f_load;
        let pumps: Vec<(usize, usize)> = pump_elements.iter().copied().zip(0..3).collect();
        let valves: Vec<(usize, Valve)> = Valve::ALL.iter().map(|&v| (v.index(), v)).collect();
        net.add_imperfections(imp, &pumps, &valves);

        let p_t = rig.tank_pressure;
        let mut y = vec![p_t; net.state_len()];
        let a_f = rig.area_forward();
        let a_b = rig.area_backward();
        // Locked-cylinder equilibrium: the load is carried by A+C (or B+D).
        let (p_ac, p_bd) = if f_load >= 0.0 {
            (p_t + (f_load + p_t * a_b - p_t * a_f).max(0.0) / a_f, p_t)
        } else {
            (p_t, p_t + (-f_load).max(0.0) / a_b)
        };
        y[nodes::A] = p_ac;
        y[nodes::C] = p_ac;
        y[nodes::B] = p_bd;
        y[nodes::D] = p_bd;
        let ri = net.rod_index().expect("rod");
        y[ri] = x0.clamp(0.0, cyl.stroke);
        y[ri + 1] = 0.0;
        // Bristles deflected to carry the residual force (F_h − F_L) at rest.
        let fh: f64 = net.hydraulic_force(&y);
        y[ri + 2] = (fh - f_load) / rig.friction.positive.sigma0;
        y[ri + 3..].iter_mut().for_each(|v| *v = 0.0);
        let integ = Integrator::new(&net, 0.0, y, opts);
        DehaBench {
            net,
            integ,
            tank: tank_b,
            suction: suction_b,
            suction_follows_tank: rig.pump.suction == PumpSuction::Tank,
            pump_elements,
        }
    }

    /// Send the valve commands (1 = energised, `deha.Command` order) at the current time.
    pub fn command(&mut self, cmd: &[bool; 11]) {
        let t = self.integ.t;
        for (valve, &c) in self.net.valves.iter_mut().zip(cmd.iter()) {
            valve.command(t, c);
        }
    }

    /// Commands currently applied (last received per valve).
    pub fn commanded(&self) -> [bool; 11] {
        let mut c = [false; 11];
        for (i, v) in self.net.valves.iter().enumerate() {
            c[i] = v.commanded();
        }
        c
    }

    /// Set the external load [N] (positive opposes forward motion).
    pub fn set_load(&mut self, f: f64) {
        self.net.load_force = f;
    }

    /// Set the reservoir pressure [Pa] (and the suction, when it is at the tank).
    pub fn set_tank_pressure(&mut self, p: f64) {
        self.net.boundaries[self.tank] = p;
        if self.suction_follows_tank {
            self.net.boundaries[self.suction] = p;
        }
    }

    /// Integrate to `t_end`.
    pub fn advance(&mut self, t_end: f64) -> Result<(), SolverError> {
        self.integ.advance(&mut self.net, t_end)
    }

    /// Current time [s].
    pub fn time(&self) -> f64 {
        self.integ.t
    }

    /// Current physical state.
    pub fn state(&self) -> DehaState {
        let y = &self.integ.y;
        let ri = self.net.rod_index().expect("rod");
        DehaState {
            t: self.integ.t,
            x: y[ri],
            v: y[ri + 1],
            p_chambers: [y[0], y[1], y[2], y[3]],
            p_pumps: [y[4], y[5], y[6]],
            p_line: y[nodes::S],
            p_tank: self.net.boundaries[self.tank],
            f_h: self.net.hydraulic_force(y),
            f_load: self.net.load_force,
            at_stop: self.net.stop != StopState::Free,
            cavitating: self.integ.cavitating,
        }
    }

    /// Opening fraction of a valve now (0 closed, 1 fully open).
    pub fn valve_opening(&self, v: Valve) -> f64 {
        self.net.valves[v.index()].opening(self.integ.t).0
    }

    /// Delivered flow of each pump now [m³/s].
    pub fn pump_delivery(&self) -> [f64; 3] {
        let q = self.net.element_flows(self.integ.t, &self.integ.y);
        [-q[self.pump_elements[0]], -q[self.pump_elements[1]], -q[self.pump_elements[2]]]
    }

    /// Energy since the start (MODEL.md §5).
    pub fn energy(&self) -> Energy {
        let q = &self.integ.integrals;
        Energy { e_in: q.pump_power.iter().sum(), e_out: q.rod_power }
    }
}

#[cfg(test)]
mod channel_tests {
    use super::{Channel, DehaState};

    #[test]
    fn every_sensor_channel_reads_its_own_field() {
        let s = DehaState {
            t: 0.0,
            x: 1.0,
            v: 0.0,
            p_chambers: [2.0, 3.0, 4.0, 5.0],
            p_pumps: [6.0, 7.0, 8.0],
            p_line: 9.0,
            p_tank: 10.0,
            f_h: 0.0,
            f_load: 11.0,
            at_stop: false,
            cavitating: false,
        };
        let names = ["x", "p_A", "p_B", "p_C", "p_D", "p_1", "p_2", "p_3", "p_S", "p_T", "F_L"];
        for (k, n) in names.iter().enumerate() {
            let c = Channel::from_name(n).unwrap();
            assert_eq!(s.channel(c), Some(k as f64 + 1.0), "{n}");
        }
        assert_eq!(s.channel(Channel::FlowMeter), None);
    }
}
