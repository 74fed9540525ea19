//! Valve-timing bench (MODEL.md §7): a constant flow (≈ 70 % of nominal) enters the
//! volume at the valve's port 1; the valve under test discharges it to tank; a
//! bypass relief valve carries the flow while the valve is closed. Command steps
//! switch the valve and the pressure at port 1 (`p_v1`) records the response: its
//! crossing times (command → 10 %, 10 → 90 % of the change) are the published
//! t_SOD/t_SOR/t_SCD/t_SCR, which include the fluid's compressibility.

use crate::components::node::Volume;
use crate::components::seat_valve::SeatValve;
use crate::network::{ElementKind, Network};
use crate::rig::{Imperfections, ReliefParams, Rig, Valve};
use crate::solver::{Integrator, SolverError, SolverOptions};

/// Bench set-up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingBenchSetup {
    /// Volume between flow source, valve port 1 and bypass [m³].
    pub volume: f64,
    /// Bench flow [m³/s].
    pub flow: f64,
    /// Bypass relief valve (sets the pressure while the valve is closed).
    pub bypass: ReliefParams,
    /// Tank pressure [Pa].
    pub tank_pressure: f64,
}

/// The simulated valve-timing bench.
#[derive(Debug, Clone)]
pub struct TimingBench {
    /// Network.
    pub net: Network,
    /// Integrator.
    pub integ: Integrator,
}

impl TimingBench {
    /// Bench for `valve`, de-energised and settled.
    pub fn new(rig: &Rig, valve: Valve, setup: TimingBenchSetup, opts: SolverOptions) -> TimingBench {
        Self::with_imperfections(rig, &Imperfections::default(), valve, setup, opts)
    }

    /// As [`TimingBench::new`], with a virtual rig's imperfections where this bench has
    /// them: entrained air in the port volume, the valve's backlash.
    pub fn with_imperfections(
        rig: &Rig,
        imp: &Imperfections,
        valve: Valve,
        setup: TimingBenchSetup,
        opts: SolverOptions,
    ) -> TimingBench {
        let mut net = Network::new(rig.fluid.clone());
        let n1 = net.add_node("port 1", Volume::Fixed(setup.volume));
        let tank = net.add_boundary("tank", setup.tank_pressure);
        net.add_seat_valve(valve.name(), n1, tank, SeatValve::at_rest(*rig.valve(valve), false, 0.0));
        net.flow_inputs.push(setup.flow);
        net.add_element("flow source", tank, n1, ElementKind::FlowSource { input: 0 });
        net.add_element("bypass relief", n1, tank, ElementKind::Relief { params: setup.bypass });
        net.add_imperfections(imp, &[], &[(0, valve)]);
        let y = vec![setup.tank_pressure; net.state_len()];
        let integ = Integrator::new(&net, 0.0, y, opts);
        TimingBench { net, integ }
    }

    /// Command the valve (1 = energised) now.
    pub fn command(&mut self, energise: bool) {
        let t = self.integ.t;
        self.net.valves[0].command(t, energise);
    }

    /// Integrate to `t_end`.
    pub fn advance(&mut self, t_end: f64) -> Result<(), SolverError> {
        self.integ.advance(&mut self.net, t_end)
    }

    /// Pressure at port 1 [Pa].
    pub fn p_v1(&self) -> f64 {
        self.integ.y[0]
    }

    /// Time [s].
    pub fn time(&self) -> f64 {
        self.integ.t
    }
}
