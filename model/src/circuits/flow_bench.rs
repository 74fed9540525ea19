//! Valve flow-coefficient bench (MODEL.md §7): a flow set by the bench (an ideal flow
//! source standing for pump + throttle, measured by the flow meter) through the open
//! valve under test, then through the return line to tank; the pressures at the
//! valve's port 1 (`p_v1`) and port 2 (`p_v2`) are measured. Direction `"12"` feeds
//! port 1, `"21"` feeds port 2.

use crate::components::node::Volume;
use crate::components::seat_valve::SeatValve;
use crate::network::{ElementKind, Network};
use crate::rig::{Imperfections, Rig, Valve};
use crate::solver::{Integrator, SolverError, SolverOptions};

/// Bench set-up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowBenchSetup {
    /// Volume of the hose at each valve port [m³].
    pub port_volume: f64,
    /// Flow coefficient of the return line to tank [m³/(s·Pa^0.5)].
    pub return_k: f64,
    /// Tank pressure [Pa].
    pub tank_pressure: f64,
}

/// State of the flow bench.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowBenchState {
    /// Time [s].
    pub t: f64,
    /// Pressure at valve port 1 [Pa].
    pub p_v1: f64,
    /// Pressure at valve port 2 [Pa].
    pub p_v2: f64,
    /// Flow through the valve, positive 1 → 2 [m³/s].
    pub q_valve: f64,
    /// Flow set by the bench (what the flow meter reads) [m³/s].
    pub q_set: f64,
}

/// The simulated flow-coefficient bench.
#[derive(Debug, Clone)]
pub struct FlowBench {
    /// Network.
    pub net: Network,
    /// Integrator.
    pub integ: Integrator,
    valve_element: usize,
}

impl FlowBench {
    /// Bench for `valve` with flow entering port 1 (`forward`) or port 2. The valve is
    /// held open (energised for a normally-closed valve, de-energised otherwise).
    pub fn new(rig: &Rig, valve: Valve, forward: bool, setup: FlowBenchSetup, opts: SolverOptions) -> FlowBench {
        Self::with_imperfections(rig, &Imperfections::default(), valve, forward, setup, opts)
    }

    /// As [`FlowBench::new`], with a virtual rig's imperfections where this bench has
    /// them: entrained air in the port hoses, the valve's backlash.
    pub fn with_imperfections(
        rig: &Rig,
        imp: &Imperfections,
        valve: Valve,
        forward: bool,
        setup: FlowBenchSetup,
        opts: SolverOptions,
    ) -> FlowBench {
        let mut net = Network::new(rig.fluid.clone());
        let n1 = net.add_node("port 1", Volume::Fixed(setup.port_volume));
        let n2 = net.add_node("port 2", Volume::Fixed(setup.port_volume));
        let tank = net.add_boundary("tank", setup.tank_pressure);
        let p = *rig.valve(valve);
        let open_energised = !p.normally_open;
        let sv = SeatValve::at_rest(p, open_energised, 0.0);
        let (valve_element, _) = net.add_seat_valve(valve.name(), n1, n2, sv);
        let (up, down) = if forward { (n1, n2) } else { (n2, n1) };
        net.flow_inputs.push(0.0);
        net.add_element("flow source", tank, up, ElementKind::FlowSource { input: 0 });
        net.add_element("return line", down, tank, ElementKind::Orifice { k: setup.return_k });
        net.add_imperfections(imp, &[], &[(0, valve)]);
        let y = vec![setup.tank_pressure; net.state_len()];
        let integ = Integrator::new(&net, 0.0, y, opts);
        FlowBench { net, integ, valve_element }
    }

    /// Set the bench flow [m³/s].
    pub fn set_flow(&mut self, q: f64) {
        self.net.flow_inputs[0] = q;
    }

    /// Integrate to `t_end`.
    pub fn advance(&mut self, t_end: f64) -> Result<(), SolverError> {
        self.integ.advance(&mut self.net, t_end)
    }

    /// Current state.
    pub fn state(&self) -> FlowBenchState {
        let y = &self.integ.y;
        let q = self.net.element_flows(self.integ.t, y);
        FlowBenchState {
            t: self.integ.t,
            p_v1: y[0],
            p_v2: y[1],
            q_valve: q[self.valve_element],
            q_set: self.net.flow_inputs[0],
        }
    }
}
