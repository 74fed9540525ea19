//! The electro-hydrostatic actuator (EHA) of MODEL.md §8: a fixed-displacement pump
//! on a variable-speed motor with its ports on the two chambers of a symmetric
//! cylinder, a relief valve from each line to the reservoir, two check valves
//! `1S1`, `1S2` feeding each line from the pressurized reservoir at p_r, and the rod
//! (LuGre, as the DEHA's).
//!
//! Nodes: A, B (each line is its chamber). Boundary: the reservoir at p_r. Lag: the
//! motor speed ([`crate::components::motor_pump`]).
//!
//! Controller ([`EhaController`]), every tick with `e = x_ref − x`:
//! `n_cmd = G·(K_p·e + K_i·∫e dt)` limited to ±n_max (G = 24000 rpm/m).

use super::comparison::{run_loop, ActuatorRun, ActuatorSample, ErrorIntegral, LoopBench};
use crate::components::cylinder;
use crate::components::motor_pump;
use crate::components::rod::{Rod, StopState};
use crate::experiment::ClosedLoopConfig;
use crate::network::{ElementKind, Lag, Network, Port, RodCoupling};
use crate::rig::{EhaControllerParams, EhaRig, MotorPumpParams};
use crate::solver::{Integrator, SolverError, SolverOptions};

/// Lag index of the motor speed.
pub const LAG_SPEED: usize = 0;

/// The simulated EHA.
#[derive(Debug, Clone)]
pub struct EhaBench {
    /// The network.
    pub net: Network,
    /// The integrator.
    pub integ: Integrator,
    /// Element index of the pump.
    pub pump_element: usize,
    pump: MotorPumpParams,
}

impl EhaBench {
    /// At rest at `x0` with the chambers in equilibrium with `f_load` (low side at p_r).
    /// `pump_leakage = false` removes the pump's internal leakage.
    pub fn new(rig: &EhaRig, x0: f64, f_load: f64, opts: SolverOptions, pump_leakage: bool) -> EhaBench {
        let mut net = Network::new(rig.fluid.clone());
        let cyl = &rig.cylinder;
        let [va, vb] = cylinder::volumes(cyl);
        let a = net.add_node("A", va);
        let b = net.add_node("B", vb);
        let res = net.add_boundary("reservoir", rig.tank_pressure);
        net.energy_reference = rig.tank_pressure;
        let mut pump = rig.pump;
        if !pump_leakage {
            pump.leakage = 0.0;
        }
        let lag = net.add_lag(Lag {
            name: "motor speed".into(),
            omega: pump.omega,
            zeta: pump.zeta,
            command: 0.0,
            scale: 10.0,
        });
        let pump_element = net.add_element("pump", a, b, ElementKind::MotorPump { lag, params: pump });
        net.add_element("relief A", a, res, ElementKind::Relief { params: rig.relief });
        net.add_element("relief B", b, res, ElementKind::Relief { params: rig.relief });
        net.set_rod(RodCoupling {
            rod: Rod { mass: rig.mass, stroke: cyl.stroke, friction: rig.friction },
            chambers: vec![(0, cyl.areas[0], 1.0), (1, cyl.areas[1], -1.0)],
        });
        net.add_element("check 1S1", res, a, ElementKind::Check { params: rig.check, state: None });
        net.add_element("check 1S2", res, b, ElementKind::Check { params: rig.check, state: None });
        net.load_force = f_load;
        let (Port::Node(ia), Port::Node(ib)) = (a, b) else { unreachable!() };
        let mut y = vec![0.0; net.state_len()];
        let (pa, pb) = cylinder::equilibrium(cyl, f_load, rig.tank_pressure);
        y[ia] = pa;
        y[ib] = pb;
        let ri = net.rod_index().expect("rod");
        y[ri] = x0.clamp(0.0, cyl.stroke);
        y[ri + 2] = (net.hydraulic_force(&y) - f_load) / rig.friction.positive.sigma0;
        let integ = Integrator::new(&net, 0.0, y, opts);
        EhaBench { net, integ, pump_element, pump }
    }

    /// Speed command [rev/s] (the speed limit applied).
    pub fn command(&mut self, n_cmd: f64) {
        self.net.lags[LAG_SPEED].command = motor_pump::limit(&self.pump, n_cmd);
    }

    /// The sample of the current state.
    pub fn sample(&self, x_ref: f64) -> ActuatorSample {
        let y = &self.integ.y;
        let ri = self.net.rod_index().expect("rod");
        let q = &self.integ.integrals;
        ActuatorSample {
            t: self.integ.t,
            x: y[ri],
            x_ref,
            f_load: self.net.load_force,
            nodes: [y[0], y[1], 0.0, 0.0, 0.0],
            lags: [y[self.net.lag_state(LAG_SPEED)], 0.0, 0.0],
            e_in: q.input_power.iter().sum(),
            e_out: q.rod_power,
            at_stop: self.net.stop != StopState::Free,
        }
    }
}

/// The EHA controller of MODEL.md §8.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EhaController {
    /// Settings.
    pub params: EhaControllerParams,
    integral: ErrorIntegral,
}

impl EhaController {
    /// A controller at rest.
    pub fn new(params: EhaControllerParams) -> EhaController {
        EhaController { params, integral: ErrorIntegral::default() }
    }

    /// One tick with error `e`: the speed command [rev/s] before the speed limit.
    pub fn step(&mut self, e: f64) -> f64 {
        let p = &self.params;
        let i = self.integral.step(e, p.period);
        p.speed_gain * (p.k_p * e + p.k_i * i)
    }
}

impl LoopBench for EhaBench {
    fn parts(&mut self) -> (&mut Network, &mut Integrator) {
        (&mut self.net, &mut self.integ)
    }
    fn sample(&self, x_ref: f64) -> ActuatorSample {
        EhaBench::sample(self, x_ref)
    }
}

/// The EHA on a closed-loop experiment (its reference, load, reservoir pressure and
/// duration; the EHA's own controller).
pub fn run_eha(rig: &EhaRig, cfg: &ClosedLoopConfig, pump_leakage: bool) -> Result<ActuatorRun, SolverError> {
    let mut rig = rig.clone();
    if let Some(p) = cfg.tank_pressure {
        rig.tank_pressure = p;
    }
    let dt = rig.controller.period;
    let mut bench = EhaBench::new(&rig, cfg.reference.initial, cfg.load.value(0.0), cfg.solver, pump_leakage);
    let mut ctrl = EhaController::new(rig.controller);
    run_loop("eha", &mut bench, cfg, dt, rig.tank_pressure, |b, e| b.command(ctrl.step(e)))
}
