//! Pump-leakage bench (MODEL.md §7): one pump alone at its speed, its outlet pressure
//! set by an adjustable pressure-relief valve to tank; the flow meter measures the
//! delivered flow through that valve, so `q_leak = D·n − q_measured`.

use crate::components::node::Volume;
use crate::network::{ElementKind, Network};
use crate::rig::{Imperfections, ReliefParams, Rig};
use crate::solver::{Integrator, SolverError, SolverOptions};

/// Bench set-up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeakageBenchSetup {
    /// Outlet volume [m³].
    pub volume: f64,
    /// Gain of the pressure-setting valve [m³/(s·Pa)].
    pub valve_gain: f64,
    /// Tank (and suction) pressure [Pa].
    pub tank_pressure: f64,
}

/// The simulated pump-leakage bench.
#[derive(Debug, Clone)]
pub struct LeakageBench {
    /// Network.
    pub net: Network,
    /// Integrator.
    pub integ: Integrator,
    relief: usize,
    gain: f64,
    tank_pressure: f64,
}

impl LeakageBench {
    /// Bench for pump `pump` (0-based) with the setting at `p_set` [Pa].
    pub fn new(rig: &Rig, pump: usize, setup: LeakageBenchSetup, p_set: f64, opts: SolverOptions) -> LeakageBench {
        Self::with_imperfections(rig, &Imperfections::default(), pump, setup, p_set, opts)
    }

    /// As [`LeakageBench::new`], with a virtual rig's imperfections where this bench
    /// has them: entrained air at the outlet, the pump's flow ripple.
    pub fn with_imperfections(
        rig: &Rig,
        imp: &Imperfections,
        pump: usize,
        setup: LeakageBenchSetup,
        p_set: f64,
        opts: SolverOptions,
    ) -> LeakageBench {
        let mut net = Network::new(rig.fluid.clone());
        let out = net.add_node("outlet", Volume::Fixed(setup.volume));
        let tank = net.add_boundary("tank", setup.tank_pressure);
        let p = &rig.pump.pumps[pump];
        let pump_element = net.add_element(
            "pump",
            out,
            tank,
            ElementKind::Pump { displacement: p.displacement, leakage: p.leakage.clone() },
        );
        let relief = net.add_element(
            "pressure-setting valve",
            out,
            tank,
            ElementKind::Relief { params: ReliefParams { p_set, k: setup.valve_gain } },
        );
        net.pump_speed = rig.pump.speed;
        net.add_imperfections(imp, &[(pump_element, pump)], &[]);
        let y = vec![setup.tank_pressure + p_set; net.state_len()];
        let integ = Integrator::new(&net, 0.0, y, opts);
        LeakageBench { net, integ, relief, gain: setup.valve_gain, tank_pressure: setup.tank_pressure }
    }

    /// Change the pressure setting [Pa].
    pub fn set_pressure(&mut self, p_set: f64) {
        self.net.elements[self.relief].kind = ElementKind::Relief { params: ReliefParams { p_set, k: self.gain } };
    }

    /// Integrate to `t_end`.
    pub fn advance(&mut self, t_end: f64) -> Result<(), SolverError> {
        self.integ.advance(&mut self.net, t_end)
    }

    /// Outlet pressure [Pa].
    pub fn outlet_pressure(&self) -> f64 {
        self.integ.y[0]
    }

    /// Delivered flow through the pressure-setting valve (the flow meter) [m³/s]
    /// (no allocation: the daemon's virtual rig reads it every tick).
    pub fn delivered_flow(&self) -> f64 {
        let ElementKind::Relief { params } = &self.net.elements[self.relief].kind else { unreachable!("relief") };
        crate::components::relief::flow(params, self.integ.y[0], self.tank_pressure).q
    }

    /// The pump's outlet is fed from and the valve discharges to this pressure [Pa].
    pub fn tank_pressure(&self) -> f64 {
        self.tank_pressure
    }
}
