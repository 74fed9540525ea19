//! The servo hydraulic actuator (SHA) of MODEL.md §8: variable-displacement pump `1P1`
//! on a constant-speed motor feeding the supply line S, relief valve `1V1` (safety),
//! two servo valves (valve 1 drives chambers A/B, valve 2 drives C/D — assumption),
//! the four-chamber cylinder of equal areas, and the rod (LuGre, as the DEHA's).
//!
//! Nodes: S, A, B, C, D. Boundary: the reservoir at p_r (pump suction and returns).
//! Lags: spool 1, spool 2 ([`crate::components::servo_valve`]), pump displacement
//! ([`crate::components::variable_pump`]).
//!
//! Controller ([`ShaController`]), every tick with `e = x_ref − x`:
//! spool `u = clamp(K_p·e/e_s + K_i·∫e dt/e_s, −1, 1)` to both valves,
//! displacement `U = min(slope·|e| + offset, 1)` (13.038 1/m, 0.3481), or, with a
//! [`crate::rig::PressureCompensator`], `U = clamp((p_set − p_s)/band, 0, 1)`.

use super::comparison::{run_loop, ActuatorRun, ActuatorSample, ErrorIntegral, LoopBench};
use crate::components::node::Volume;
use crate::components::rod::{Rod, StopState};
use crate::components::servo_valve;
use crate::experiment::ClosedLoopConfig;
use crate::network::{ElementKind, Lag, Network, Port, RodCoupling};
use crate::rig::{ShaControllerParams, ShaRig};
use crate::solver::{Integrator, SolverError, SolverOptions};

/// Node indices of the SHA network.
pub mod nodes {
    /// Supply line S.
    pub const S: usize = 0;
    /// Chambers A..D.
    pub const CHAMBERS: [usize; 4] = [1, 2, 3, 4];
}

/// Lag indices of the SHA network: spool of valve 1, spool of valve 2, pump displacement.
pub const LAG_SPOOL: [usize; 2] = [0, 1];
/// Lag index of the pump displacement.
pub const LAG_PUMP: usize = 2;

/// The simulated SHA: network plus integrator.
#[derive(Debug, Clone)]
pub struct ShaBench {
    /// The network.
    pub net: Network,
    /// The integrator.
    pub integ: Integrator,
    /// Element indices of the two servo-valve leakages.
    pub leak_elements: [usize; 2],
}

impl ShaBench {
    /// At rest at `x0`, every node at p_r, spools centred, the displacement at its offset.
    /// `servo_leakage = false` removes the servo valves' internal leakage.
    pub fn new(rig: &ShaRig, x0: f64, f_load: f64, opts: SolverOptions, servo_leakage: bool) -> ShaBench {
        let mut net = Network::new(rig.fluid.clone());
        let cyl = &rig.cylinder;
        net.add_node("S", Volume::Fixed(rig.supply_volume));
        for (i, name) in ["A", "B", "C", "D"].iter().enumerate() {
            net.add_node(
                name,
                Volume::Chamber {
                    dead: cyl.dead_volumes[i],
                    area: cyl.areas[i],
                    stroke: cyl.stroke,
                    grows: i % 2 == 0,
                },
            );
        }
        let tank = net.add_boundary("reservoir", rig.tank_pressure);
        net.energy_reference = rig.tank_pressure;
        let node = Port::Node;
        let s = node(nodes::S);
        let sv = &rig.servo;
        for k in 0..2 {
            net.add_lag(Lag {
                name: format!("spool {}", k + 1),
                omega: sv.omega,
                zeta: sv.zeta,
                command: 0.0,
                scale: 1.0,
            });
        }
        let pump_lag = net.add_lag(Lag {
            name: "pump displacement".into(),
            omega: rig.pump.omega,
            zeta: rig.pump.zeta,
            command: rig.controller.displacement_offset,
            scale: 1.0,
        });
        debug_assert_eq!(pump_lag, LAG_PUMP);
        net.add_element(
            "pump 1P1",
            s,
            tank,
            ElementKind::VariablePump { lag: pump_lag, params: Box::new(rig.pump.clone()) },
        );
        net.add_element("relief 1V1", s, tank, ElementKind::Relief { params: rig.relief });
        let k_e = servo_valve::edge_coefficient(sv);
        let mut leak_elements = [usize::MAX; 2];
        for (v, lag) in LAG_SPOOL.iter().enumerate() {
            let (a, b) = (node(nodes::CHAMBERS[2 * v]), node(nodes::CHAMBERS[2 * v + 1]));
            let n = ["1V2", "1V3"][v];
            let edge = |sign| ElementKind::ServoEdge { lag: *lag, k: k_e, sign };
            net.add_element(&format!("{n} P→{}", ["A", "C"][v]), s, a, edge(1.0));
            net.add_element(&format!("{n} {}→T", ["B", "D"][v]), b, tank, edge(1.0));
            net.add_element(&format!("{n} P→{}", ["B", "D"][v]), s, b, edge(-1.0));
            net.add_element(&format!("{n} {}→T", ["A", "C"][v]), a, tank, edge(-1.0));
            if servo_leakage {
                leak_elements[v] = net.add_element(
                    &format!("{n} leakage"),
                    s,
                    tank,
                    ElementKind::ServoLeak { lag: *lag, params: *sv },
                );
            }
        }
        for (k, (a, b)) in [(1, 2), (2, 3), (3, 4)].iter().enumerate() {
            net.add_element("cylinder leak", node(*a), node(*b), ElementKind::Laminar { c: cyl.leakage[k] });
        }
        net.set_rod(RodCoupling {
            rod: Rod { mass: rig.mass, stroke: cyl.stroke, friction: rig.friction },
            chambers: (0..4).map(|i| (nodes::CHAMBERS[i], cyl.areas[i], if i % 2 == 0 { 1.0 } else { -1.0 })).collect(),
        });
        net.load_force = f_load;
        let mut y = vec![rig.tank_pressure; net.state_len()];
        let ri = net.rod_index().expect("rod");
        y[ri] = x0.clamp(0.0, cyl.stroke);
        y[ri + 1] = 0.0;
        y[ri + 2] = (net.hydraulic_force(&y) - f_load) / rig.friction.positive.sigma0;
        for k in 0..net.lags.len() {
            let si = net.lag_state(k);
            y[si] = net.lags[k].command;
            y[si + 1] = 0.0;
        }
        let integ = Integrator::new(&net, 0.0, y, opts);
        ShaBench { net, integ, leak_elements }
    }

    /// Spool command to both valves and displacement command.
    pub fn command(&mut self, spool: f64, displacement: f64) {
        for k in LAG_SPOOL {
            self.net.lags[k].command = spool;
        }
        self.net.lags[LAG_PUMP].command = displacement;
    }

    /// The sample of the current state.
    pub fn sample(&self, x_ref: f64) -> ActuatorSample {
        let y = &self.integ.y;
        let ri = self.net.rod_index().expect("rod");
        let q = &self.integ.integrals;
        let lag = |k: usize| y[self.net.lag_state(k)];
        ActuatorSample {
            t: self.integ.t,
            x: y[ri],
            x_ref,
            f_load: self.net.load_force,
            nodes: [y[0], y[1], y[2], y[3], y[4]],
            lags: [lag(0), lag(1), lag(2)],
            e_in: q.input_power.iter().sum(),
            e_out: q.rod_power,
            at_stop: self.net.stop != StopState::Free,
        }
    }
}

/// The SHA controller of MODEL.md §8.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShaController {
    /// Settings.
    pub params: ShaControllerParams,
    integral: ErrorIntegral,
}

impl ShaController {
    /// A controller at rest.
    pub fn new(params: ShaControllerParams) -> ShaController {
        ShaController { params, integral: ErrorIntegral::default() }
    }

    /// One tick with error `e` and supply pressure `p_s`: `(spool command,
    /// displacement command)`.
    pub fn step(&mut self, e: f64, p_s: f64) -> (f64, f64) {
        let p = &self.params;
        let i = self.integral.step(e, p.period);
        let u = ((p.k_p * e + p.k_i * i) / p.error_scale).clamp(-1.0, 1.0);
        let disp = match p.compensator {
            None => (p.displacement_slope * e.abs() + p.displacement_offset).min(1.0),
            Some(c) => ((c.pressure - p_s) / c.band).clamp(0.0, 1.0),
        };
        (u, disp)
    }
}

impl LoopBench for ShaBench {
    fn parts(&mut self) -> (&mut Network, &mut Integrator) {
        (&mut self.net, &mut self.integ)
    }
    fn sample(&self, x_ref: f64) -> ActuatorSample {
        ShaBench::sample(self, x_ref)
    }
}

/// The SHA on a closed-loop experiment (its reference, load, reservoir pressure and
/// duration; the SHA's own controller).
pub fn run_sha(rig: &ShaRig, cfg: &ClosedLoopConfig, servo_leakage: bool) -> Result<ActuatorRun, SolverError> {
    let mut rig = rig.clone();
    if let Some(p) = cfg.tank_pressure {
        rig.tank_pressure = p;
    }
    let dt = rig.controller.period;
    let mut bench = ShaBench::new(&rig, cfg.reference.initial, cfg.load.value(0.0), cfg.solver, servo_leakage);
    let mut ctrl = ShaController::new(rig.controller);
    run_loop("sha", &mut bench, cfg, dt, rig.tank_pressure, |b, e| {
        let (u, disp) = ctrl.step(e, b.integ.y[nodes::S]);
        b.command(u, disp);
    })
}
