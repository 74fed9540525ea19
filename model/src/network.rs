//! The lumped hydraulic network: nodes with volume, elements between nodes (or
//! between a node and a boundary of imposed pressure), and optionally the rod that
//! couples the chamber nodes to the mechanics.
//!
//! State vector layout: `[p_0 … p_{N−1}] [x v z]? [s w]*` — node pressures, the rod
//! (position, velocity, LuGre bristle state) when present, and the poppet opening
//! and its rate of every dynamic check valve. Seat valves carry no state here: their
//! closing elements move analytically ([`crate::components::seat_valve`]).
//!
//! [`Network::eval`] gives the right-hand side, optionally its Jacobian and its
//! explicit time derivative (from the valves' motion), and the integrands of the
//! quadratures the solver accumulates (per-element flows, per-node compression and
//! displacement, energy).

use crate::components::check_valve;
use crate::components::flow_ripple::Ripple;
use crate::components::node::{self, effective_bulk_modulus, Volume};
use crate::components::rod::{Rod, StopState};
use crate::components::seat_valve::SeatValve;
use crate::components::{entrained_air, friction_drift};
use crate::components::{lag, laminar, motor_pump, orifice, pump, relief, servo_valve, variable_pump, Flow};
use crate::rig::{
    CheckValveParams, EntrainedAir, Fluid, FrictionDrift, Imperfections, MotorPumpParams, PumpLeakage, ReliefParams,
    ServoValveParams, Valve, VariablePumpParams,
};
use nalgebra::DMatrix;

/// One end of an element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Port {
    /// A node with volume (index into [`Network::nodes`]).
    Node(usize),
    /// A boundary of imposed pressure (index into [`Network::boundaries`]).
    Boundary(usize),
}

/// What an element is.
#[derive(Debug, Clone, PartialEq)]
pub enum ElementKind {
    /// Turbulent orifice, `k` [m³/(s·Pa^0.5)].
    Orifice {
        /// Flow coefficient.
        k: f64,
    },
    /// Laminar leak, `c` [m³/(s·Pa)].
    Laminar {
        /// Leakage coefficient.
        c: f64,
    },
    /// On/off seat valve (index into [`Network::valves`]); port a = valve port 1.
    SeatValve {
        /// Valve index.
        valve: usize,
    },
    /// Check valve a → b.
    Check {
        /// Parameters.
        params: CheckValveParams,
        /// State index of the poppet opening when the valve is dynamic.
        state: Option<usize>,
    },
    /// Fixed-displacement pump: a = outlet, b = suction; runs at [`Network::pump_speed`].
    Pump {
        /// Displacement [m³/rev].
        displacement: f64,
        /// Internal leakage.
        leakage: PumpLeakage,
    },
    /// Relief valve a → b.
    Relief {
        /// Parameters.
        params: ReliefParams,
    },
    /// Ideal flow source a → b of `Network::flow_inputs[input]` [m³/s].
    FlowSource {
        /// Input index.
        input: usize,
    },
    /// One metering edge of a servo valve ([`servo_valve::edge_flow`]), opening for
    /// `sign·x_s > 0` with the spool position of lag `lag`.
    ServoEdge {
        /// Lag (spool) index into [`Network::lags`].
        lag: usize,
        /// Full-open coefficient k_e [m³/(s·Pa^0.5)].
        k: f64,
        /// +1 (P→A, B→T) or −1 (P→B, A→T).
        sign: f64,
    },
    /// Internal leakage supply a → return b of a servo valve ([`servo_valve::leakage`]).
    ServoLeak {
        /// Lag (spool) index.
        lag: usize,
        /// Valve parameters.
        params: ServoValveParams,
    },
    /// Variable-displacement pump, a = outlet, b = suction ([`variable_pump::flow`]);
    /// relative displacement from lag `lag`.
    VariablePump {
        /// Lag (displacement) index.
        lag: usize,
        /// Parameters.
        params: Box<VariablePumpParams>,
    },
    /// Fixed-displacement pump on a variable-speed motor, a = port 1, b = port 2
    /// ([`motor_pump::flow`]); shaft speed [rev/s] from lag `lag`.
    MotorPump {
        /// Lag (speed) index.
        lag: usize,
        /// Parameters.
        params: MotorPumpParams,
    },
}

/// A commanded quantity with second-order dynamics ([`lag`]): a servo spool, a pump
/// displacement, a motor speed. Its state `(s, ṡ)` follows the node, rod and poppet
/// states.
#[derive(Debug, Clone, PartialEq)]
pub struct Lag {
    /// Name (for reports).
    pub name: String,
    /// Natural frequency ω [rad/s].
    pub omega: f64,
    /// Damping ratio ζ [-].
    pub zeta: f64,
    /// Command (set by the circuit's controller; piecewise constant between ticks).
    pub command: f64,
    /// Typical magnitude of the state, for the solver's absolute tolerance.
    pub scale: f64,
}

/// An element between two ports; positive flow is from `a` to `b`.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// Name (for reports and tests).
    pub name: String,
    /// Upstream port for positive flow.
    pub a: Port,
    /// Downstream port for positive flow.
    pub b: Port,
    /// Kind and parameters.
    pub kind: ElementKind,
}

/// A node with volume.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// Name (`"A"`, `"S"`, `"P1"` …).
    pub name: String,
    /// Volume law.
    pub volume: Volume,
}

/// The rod and how the chambers act on it.
#[derive(Debug, Clone, PartialEq)]
pub struct RodCoupling {
    /// Rod parameters.
    pub rod: Rod,
    /// (node, area, sign): force contribution `sign·area·p_node` (+1 for A and C).
    pub chambers: Vec<(usize, f64, f64)>,
}

/// Integrands of the quantities the solver integrates alongside the state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Quadrature {
    /// Flow of each element a → b [m³/s].
    pub element_flow: Vec<f64>,
    /// Compression rate of each node, `V/β_eff·dp/dt` [m³/s].
    pub node_compression: Vec<f64>,
    /// Volume change rate of each node, `dV/dt` [m³/s].
    pub node_displacement: Vec<f64>,
    /// Hydraulic power delivered by each pump element, `q_out·Δp` [W] (0 for others).
    pub pump_power: Vec<f64>,
    /// Mechanical output power `F_h·v` [W].
    pub rod_power: f64,
    /// Power each element dissipates [W]: `q·(p_a − p_b)` for passive elements, the
    /// internal leakage's `q_leak·Δp` for pumps, 0 for ideal flow sources. (These and
    /// the two below are integrated trapezoidally: with `track_volumes` off.)
    pub element_loss: Vec<f64>,
    /// Displacement power of each pump element, `q_th·Δp` [W] (0 for others).
    pub input_power: Vec<f64>,
    /// Rate of compression energy of each node, `(p − p_ref)·V/β_eff·dp/dt` [W], with
    /// `p_ref` = [`Network::energy_reference`].
    pub node_energy: Vec<f64>,
}

impl Quadrature {
    fn zeroed(n_elem: usize, n_nodes: usize) -> Quadrature {
        Quadrature {
            element_flow: vec![0.0; n_elem],
            node_compression: vec![0.0; n_nodes],
            node_displacement: vec![0.0; n_nodes],
            pump_power: vec![0.0; n_elem],
            rod_power: 0.0,
            element_loss: vec![0.0; n_elem],
            input_power: vec![0.0; n_elem],
            node_energy: vec![0.0; n_nodes],
        }
    }

    /// `self += a·other` componentwise.
    pub fn add_scaled(&mut self, a: f64, other: &Quadrature) {
        let axpy = |x: &mut Vec<f64>, y: &Vec<f64>| x.iter_mut().zip(y).for_each(|(x, y)| *x += a * y);
        axpy(&mut self.element_flow, &other.element_flow);
        axpy(&mut self.node_compression, &other.node_compression);
        axpy(&mut self.node_displacement, &other.node_displacement);
        axpy(&mut self.pump_power, &other.pump_power);
        self.rod_power += a * other.rod_power;
        axpy(&mut self.element_loss, &other.element_loss);
        axpy(&mut self.input_power, &other.input_power);
        axpy(&mut self.node_energy, &other.node_energy);
    }
}

/// Scratch space reused by [`Network::eval`] (no allocation per call).
#[derive(Debug, Clone)]
pub struct Scratch {
    q_net: Vec<f64>,
    dq: Vec<f64>,
    dq_dt: Vec<f64>,
    dq_ds: Vec<(usize, usize, f64)>,
    flows: Vec<Flow>,
    flow_dt: Vec<f64>,
    flow_ds: Vec<f64>,
}

/// Derivatives of the volume quadratures' integrands at the point where the Jacobian
/// was evaluated: what a Rosenbrock method needs to integrate them as part of the
/// system (so node volume balances close to round-off; see [`crate::solver`]).
#[derive(Debug, Clone, Default)]
pub struct QuadratureGradient {
    /// Per element: (state index, ∂q/∂y) for up to three states.
    pub element: Vec<[(usize, f64); 3]>,
    /// Per element: ∂q/∂t (valve motion).
    pub element_dt: Vec<f64>,
    /// Per node: V/β_eff (compression = V/β_eff·dp/dt).
    pub comp_scale: Vec<f64>,
    /// Per node: ∂(V/β_eff)/∂p · dp/dt.
    pub comp_dp: Vec<f64>,
    /// Per node: ∂(V/β_eff)/∂x · dp/dt.
    pub comp_dx: Vec<f64>,
    /// Per node: dV/dx when the rod is free (displacement = dV/dx·v), else 0.
    pub disp_dv: Vec<f64>,
    /// Index of x in the state.
    pub x_index: Option<usize>,
}

/// The hydraulic network with its discrete state (rod at a stop, friction direction).
#[derive(Debug, Clone)]
pub struct Network {
    /// Fluid properties.
    pub fluid: Fluid,
    /// Nodes with volume.
    pub nodes: Vec<Node>,
    /// Imposed pressures [Pa] (tank, sources), set by the circuit's inputs.
    pub boundaries: Vec<f64>,
    /// Names of the boundaries.
    pub boundary_names: Vec<String>,
    /// Elements.
    pub elements: Vec<Element>,
    /// Seat-valve actuators referenced by [`ElementKind::SeatValve`].
    pub valves: Vec<SeatValve>,
    /// Rod, when the circuit has a cylinder.
    pub rod: Option<RodCoupling>,
    /// Shaft speed of every pump element [rev/s].
    pub pump_speed: f64,
    /// Values of the flow sources [m³/s].
    pub flow_inputs: Vec<f64>,
    /// External load force on the rod [N] (positive opposes forward motion).
    pub load_force: f64,
    /// End-stop state of the rod.
    pub stop: StopState,
    /// Direction of the last non-zero velocity (`true` = positive).
    pub last_positive: bool,
    /// Commanded second-order lags (servo spools, pump displacements, motor speeds).
    pub lags: Vec<Lag>,
    /// Reference pressure of the compression energy [Pa] (the circuit's reservoir).
    pub energy_reference: f64,
    /// Entrained air in every node (a virtual rig's imperfection; `None` = constant β).
    pub entrained_air: Option<EntrainedAir>,
    /// Flow ripple of pump elements, `(element index, ripple)` (a virtual rig's
    /// imperfection; empty = steady delivery).
    pub pump_ripple: Vec<(usize, Ripple)>,
    /// Friction drift of the rod (a virtual rig's imperfection; `None` = constant).
    pub friction_drift: Option<FrictionDrift>,
    n_dyn_checks: usize,
}

impl Network {
    /// Empty network with the given fluid.
    pub fn new(fluid: Fluid) -> Network {
        Network {
            fluid,
            nodes: Vec::new(),
            boundaries: Vec::new(),
            boundary_names: Vec::new(),
            elements: Vec::new(),
            valves: Vec::new(),
            rod: None,
            pump_speed: 0.0,
            flow_inputs: Vec::new(),
            load_force: 0.0,
            stop: StopState::Free,
            last_positive: true,
            lags: Vec::new(),
            energy_reference: 0.0,
            entrained_air: None,
            pump_ripple: Vec::new(),
            friction_drift: None,
            n_dyn_checks: 0,
        }
    }

    /// Give the network a virtual rig's imperfections where this circuit has them:
    /// entrained air in every node, friction drift on the rod (if any), ripple on the
    /// pump elements `pumps` (`(element, pump index)`), backlash on the seat valves
    /// `valves` (`(index into [`Network::valves`], which valve)`). With
    /// [`Imperfections::default`] the network is unchanged.
    pub fn add_imperfections(&mut self, imp: &Imperfections, pumps: &[(usize, usize)], valves: &[(usize, Valve)]) {
        self.entrained_air = imp.entrained_air;
        if self.rod.is_some() {
            self.friction_drift = imp.friction_drift;
        }
        if let Some(r) = &imp.pump_ripple {
            self.pump_ripple = pumps
                .iter()
                .map(|&(e, i)| {
                    let phase = r.phases.get(i).copied().unwrap_or(0.0);
                    (e, Ripple { amplitude: r.amplitude, teeth: f64::from(r.teeth), phase })
                })
                .collect();
        }
        for &(vi, v) in valves {
            let b = imp.valve_hysteresis[v.index()];
            if b > 0.0 {
                self.valves[vi].set_hysteresis(b);
            }
        }
    }

    /// Effective bulk modulus and ∂β/∂p at node pressure p: the model's
    /// ([`effective_bulk_modulus`]) or, with entrained air, the mixture's
    /// ([`entrained_air::bulk_modulus`]).
    #[inline]
    fn bulk_modulus(&self, p: f64) -> (f64, f64) {
        match &self.entrained_air {
            None => effective_bulk_modulus(self.fluid.bulk_modulus, self.fluid.vapour_pressure, p),
            Some(air) => entrained_air::bulk_modulus(self.fluid.bulk_modulus, air, self.fluid.vapour_pressure, p),
        }
    }

    /// The ripple of pump element `ei` at time t: `(q_th/(D·n), ∂/∂t)`, `None` without.
    #[inline]
    fn ripple_of(&self, ei: usize, t: f64) -> Option<(f64, f64)> {
        self.pump_ripple.iter().find(|(e, _)| *e == ei).map(|(_, r)| r.factor(self.pump_speed, t))
    }

    /// Add a node; returns its port.
    pub fn add_node(&mut self, name: &str, volume: Volume) -> Port {
        assert!(self.rod.is_none() && self.n_dyn_checks == 0, "add nodes before the rod and dynamic check valves");
        self.nodes.push(Node { name: name.into(), volume });
        Port::Node(self.nodes.len() - 1)
    }

    /// Add a boundary of imposed pressure; returns its port.
    pub fn add_boundary(&mut self, name: &str, pressure: f64) -> Port {
        self.boundaries.push(pressure);
        self.boundary_names.push(name.into());
        Port::Boundary(self.boundaries.len() - 1)
    }

    /// Add an element; returns its index.
    pub fn add_element(&mut self, name: &str, a: Port, b: Port, kind: ElementKind) -> usize {
        let kind = match kind {
            ElementKind::Check { params, .. } if params.dynamic.is_some() => {
                let state = self.n_rod_states() + self.nodes.len() + 2 * self.n_dyn_checks;
                self.n_dyn_checks += 1;
                ElementKind::Check { params, state: Some(state) }
            }
            ElementKind::Check { params, .. } => ElementKind::Check { params, state: None },
            k => k,
        };
        self.elements.push(Element { name: name.into(), a, b, kind });
        self.elements.len() - 1
    }

    /// Add a seat valve between `port1` and `port2`; returns (element, valve) indices.
    pub fn add_seat_valve(&mut self, name: &str, port1: Port, port2: Port, valve: SeatValve) -> (usize, usize) {
        self.valves.push(valve);
        let vi = self.valves.len() - 1;
        (self.add_element(name, port1, port2, ElementKind::SeatValve { valve: vi }), vi)
    }

    /// Attach the rod (after all nodes, before dynamic check valves).
    pub fn set_rod(&mut self, coupling: RodCoupling) {
        assert!(self.n_dyn_checks == 0, "attach the rod before dynamic check valves");
        self.rod = Some(coupling);
    }

    /// Add a commanded lag at rest at `initial`; returns its index.
    pub fn add_lag(&mut self, lag: Lag) -> usize {
        self.lags.push(lag);
        self.lags.len() - 1
    }

    /// Index of lag `k`'s value in the state (its rate is the next one): after the
    /// nodes, the rod and every dynamic check valve's poppet.
    #[inline]
    pub fn lag_state(&self, k: usize) -> usize {
        self.nodes.len() + self.n_rod_states() + 2 * self.n_dyn_checks + 2 * k
    }

    fn n_rod_states(&self) -> usize {
        if self.rod.is_some() {
            3
        } else {
            0
        }
    }

    /// Length of the state vector.
    pub fn state_len(&self) -> usize {
        self.nodes.len() + self.n_rod_states() + 2 * self.n_dyn_checks + 2 * self.lags.len()
    }

    /// Index of the rod position x in the state (velocity +1, bristle state +2).
    pub fn rod_index(&self) -> Option<usize> {
        self.rod.as_ref().map(|_| self.nodes.len())
    }

    /// Scratch buffers sized for this network.
    pub fn scratch(&self) -> Scratch {
        let n = self.nodes.len();
        Scratch {
            q_net: vec![0.0; n],
            dq: vec![0.0; n * n],
            dq_dt: vec![0.0; n],
            dq_ds: Vec::with_capacity(
                4 * self.n_dyn_checks + 1 + if self.lags.is_empty() { 0 } else { 2 * self.elements.len() },
            ),
            flows: vec![Flow::default(); self.elements.len()],
            flow_dt: vec![0.0; self.elements.len()],
            flow_ds: vec![0.0; self.elements.len()],
        }
    }

    /// Zeroed quadrature integrands sized for this network.
    pub fn quadrature(&self) -> Quadrature {
        Quadrature::zeroed(self.elements.len(), self.nodes.len())
    }

    /// Typical magnitude of each state, for the solver's absolute tolerances.
    pub fn state_scales(&self) -> Vec<f64> {
        let mut s = vec![1e5; self.nodes.len()];
        if self.rod.is_some() {
            s.extend([1e-3, 1e-2, 1e-5]);
        }
        for _ in 0..self.n_dyn_checks {
            s.extend([1.0, 1e3]);
        }
        for l in &self.lags {
            s.extend([l.scale, l.scale * l.omega]);
        }
        s
    }

    #[inline]
    fn pressure(&self, y: &[f64], p: Port) -> f64 {
        match p {
            Port::Node(i) => y[i],
            Port::Boundary(j) => self.boundaries[j],
        }
    }

    /// Rod position from a state vector (0 when there is no rod).
    #[inline]
    pub fn rod_x(&self, y: &[f64]) -> f64 {
        self.rod_index().map_or(0.0, |i| y[i])
    }

    /// Hydraulic force `F_h = Σ sign·A·p` on the rod.
    pub fn hydraulic_force(&self, y: &[f64]) -> f64 {
        self.rod.as_ref().map_or(0.0, |r| r.chambers.iter().map(|&(n, a, s)| s * a * y[n]).sum())
    }

    /// Flow of every element at (t, y) (for reports and sensors; not on the hot path).
    pub fn element_flows(&self, t: f64, y: &[f64]) -> Vec<f64> {
        let mut s = self.scratch();
        let mut f = vec![0.0; self.state_len()];
        let mut q = self.quadrature();
        self.eval(t, y, &mut f, None, None, Some(&mut q), &mut s);
        q.element_flow
    }

    /// Right-hand side `f = dy/dt` at (t, y); optionally the Jacobian `∂f/∂y`, the
    /// explicit time derivative `∂f/∂t` and the quadrature integrands.
    #[allow(clippy::too_many_arguments)]
    pub fn eval(
        &self,
        t: f64,
        y: &[f64],
        f: &mut [f64],
        mut jac: Option<&mut DMatrix<f64>>,
        mut ft: Option<&mut [f64]>,
        mut quad: Option<&mut Quadrature>,
        s: &mut Scratch,
    ) {
        let n = self.nodes.len();
        let want_jac = jac.is_some();
        s.q_net.iter_mut().for_each(|v| *v = 0.0);
        s.dq_dt.iter_mut().for_each(|v| *v = 0.0);
        if want_jac {
            s.dq.iter_mut().for_each(|v| *v = 0.0);
            s.dq_ds.clear();
        }
        if let Some(j) = jac.as_deref_mut() {
            j.fill(0.0);
        }
        let rho = self.fluid.density;
        let p_tr = self.fluid.laminar_transition;
        let x = self.rod_x(y);
        let (v, z) = match self.rod_index() {
            Some(i) => (y[i + 1], y[i + 2]),
            None => (0.0, 0.0),
        };

        // Element flows into the node balances.
        for (ei, e) in self.elements.iter().enumerate() {
            let pa = self.pressure(y, e.a);
            let pb = self.pressure(y, e.b);
            let (fl, dqdt) = match &e.kind {
                ElementKind::Orifice { k } => (orifice::flow(*k, pa, pb, p_tr), 0.0),
                ElementKind::Laminar { c } => (laminar::flow(*c, pa, pb), 0.0),
                ElementKind::SeatValve { valve } => self.valves[*valve].flow(t, pa, pb, rho, p_tr),
                ElementKind::Check { params, state: None } => {
                    let (q, dq) = check_valve::static_flow(params, pa - pb, p_tr);
                    (Flow { q, dq_dpa: dq, dq_dpb: -dq }, 0.0)
                }
                ElementKind::Check { params, state: Some(si) } => {
                    let (q, dq, dq_ds) = check_valve::flow_at_opening(params, pa - pb, y[*si], p_tr);
                    s.flow_ds[ei] = if y[*si] < 1.0 { dq_ds } else { 0.0 };
                    if want_jac && dq_ds != 0.0 && y[*si] < 1.0 {
                        if let Port::Node(i) = e.a {
                            s.dq_ds.push((i, *si, -dq_ds));
                        }
                        if let Port::Node(i) = e.b {
                            s.dq_ds.push((i, *si, dq_ds));
                        }
                    }
                    (Flow { q, dq_dpa: dq, dq_dpb: -dq }, 0.0)
                }
                ElementKind::Pump { displacement, leakage } => match self.ripple_of(ei, t) {
                    None => (pump::flow(*displacement, self.pump_speed, leakage, pa, pb), 0.0),
                    Some((r, dr)) => {
                        // Flow is oriented outlet → suction: −(delivery), so ∂q/∂t = −D·n·∂r/∂t.
                        let fl = pump::flow(*displacement * r, self.pump_speed, leakage, pa, pb);
                        (fl, -displacement * self.pump_speed * dr)
                    }
                },
                ElementKind::Relief { params } => (relief::flow(params, pa, pb), 0.0),
                ElementKind::FlowSource { input } => {
                    (Flow { q: self.flow_inputs[*input], dq_dpa: 0.0, dq_dpb: 0.0 }, 0.0)
                }
                ElementKind::ServoEdge { lag, k, sign } => {
                    let si = self.lag_state(*lag);
                    let (fl, dq_dx) = servo_valve::edge_flow(*k, *sign, y[si], pa, pb, p_tr);
                    self.push_state_partial(e, si, dq_dx, want_jac, s, ei);
                    (fl, 0.0)
                }
                ElementKind::ServoLeak { lag, params } => {
                    let si = self.lag_state(*lag);
                    let (fl, dq_dx) = servo_valve::leakage(params, y[si], pa, pb, p_tr);
                    self.push_state_partial(e, si, dq_dx, want_jac, s, ei);
                    (fl, 0.0)
                }
                ElementKind::VariablePump { lag, params } => {
                    let si = self.lag_state(*lag);
                    let (fl, dq_du) = variable_pump::flow(params, y[si], pa, pb);
                    self.push_state_partial(e, si, dq_du, want_jac, s, ei);
                    (fl, 0.0)
                }
                ElementKind::MotorPump { lag, params } => {
                    let si = self.lag_state(*lag);
                    let (fl, dq_dn) = motor_pump::flow(params, y[si], pa, pb);
                    self.push_state_partial(e, si, dq_dn, want_jac, s, ei);
                    (fl, 0.0)
                }
            };
            s.flows[ei] = fl;
            s.flow_dt[ei] = dqdt;
            if let Port::Node(i) = e.a {
                s.q_net[i] -= fl.q;
                s.dq_dt[i] -= dqdt;
                if want_jac {
                    s.dq[i * n + i] -= fl.dq_dpa;
                    if let Port::Node(j) = e.b {
                        s.dq[i * n + j] -= fl.dq_dpb;
                    }
                }
            }
            if let Port::Node(j) = e.b {
                s.q_net[j] += fl.q;
                s.dq_dt[j] += dqdt;
                if want_jac {
                    s.dq[j * n + j] += fl.dq_dpb;
                    if let Port::Node(i) = e.a {
                        s.dq[j * n + i] += fl.dq_dpa;
                    }
                }
            }
        }

        let rod_free = self.rod.is_some() && self.stop == StopState::Free;
        let v_eff = if rod_free { v } else { 0.0 };

        // Node pressures (components::node::pressure_rate).
        for i in 0..n {
            let (vol, dvol_dx) = self.nodes[i].volume.at(x);
            let (beta, dbeta) = self.bulk_modulus(y[i]);
            let r = node::pressure_rate(beta, dbeta, vol, dvol_dx, s.q_net[i], v_eff);
            let c = r.per_inflow;
            f[i] = r.dp_dt;
            if let Some(q) = quad.as_deref_mut() {
                q.node_compression[i] = vol / beta * f[i];
                q.node_displacement[i] = r.displacement;
                q.node_energy[i] = (y[i] - self.energy_reference) * q.node_compression[i];
            }
            if let Some(ft) = ft.as_deref_mut() {
                ft[i] = c * s.dq_dt[i];
            }
            if let Some(j) = jac.as_deref_mut() {
                for k in 0..n {
                    j[(i, k)] = c * s.dq[i * n + k];
                }
                j[(i, i)] += r.d_dp;
                if let Some(ri) = self.rod_index() {
                    if rod_free && dvol_dx != 0.0 {
                        j[(i, ri)] = r.d_dx;
                        j[(i, ri + 1)] = r.d_dv;
                    }
                }
            }
        }
        if let Some(j) = jac.as_deref_mut() {
            for &(i, si, d) in &s.dq_ds {
                let (vol, _) = self.nodes[i].volume.at(x);
                let (beta, _) = self.bulk_modulus(y[i]);
                j[(i, si)] += beta / vol * d;
            }
        }

        // Rod.
        let mut f_h = 0.0;
        if let (Some(rc), Some(ri)) = (&self.rod, self.rod_index()) {
            f_h = rc.chambers.iter().map(|&(nd, a, sg)| sg * a * y[nd]).sum();
            if rod_free {
                let ev = match &self.friction_drift {
                    None => rc.rod.eval(v, z, f_h, self.load_force, self.last_positive),
                    Some(d) => {
                        let fr = friction_drift::at(d, &rc.rod.friction, t);
                        rc.rod.eval_with(&fr, v, z, f_h, self.load_force, self.last_positive)
                    }
                };
                let m = rc.rod.mass;
                f[ri] = v;
                f[ri + 1] = ev.accel;
                f[ri + 2] = ev.lugre.zdot;
                if let Some(j) = jac.as_deref_mut() {
                    j[(ri, ri + 1)] = 1.0;
                    for &(nd, a, sg) in &rc.chambers {
                        j[(ri + 1, nd)] = sg * a / m;
                    }
                    j[(ri + 1, ri + 1)] = -ev.lugre.df_dv / m;
                    j[(ri + 1, ri + 2)] = -ev.lugre.df_dz / m;
                    j[(ri + 2, ri + 1)] = ev.lugre.dzdot_dv;
                    j[(ri + 2, ri + 2)] = ev.lugre.dzdot_dz;
                }
            } else {
                f[ri] = 0.0;
                f[ri + 1] = 0.0;
                f[ri + 2] = 0.0;
            }
            if let Some(ft) = ft.as_deref_mut() {
                ft[ri] = 0.0;
                ft[ri + 1] = 0.0;
                ft[ri + 2] = 0.0;
            }
        }

        // Dynamic check-valve poppets (components::check_valve::poppet_rate).
        for e in &self.elements {
            if let ElementKind::Check { params, state: Some(si) } = &e.kind {
                let (w, zeta) = params.dynamic.expect("dynamic check valve");
                let dp = self.pressure(y, e.a) - self.pressure(y, e.b);
                let r = check_valve::poppet_rate(params, w, zeta, dp, y[*si], y[si + 1]);
                f[*si] = r.ds_dt;
                f[si + 1] = r.dsdot_dt;
                if let Some(ft) = ft.as_deref_mut() {
                    ft[*si] = 0.0;
                    ft[si + 1] = 0.0;
                }
                if let Some(j) = jac.as_deref_mut() {
                    j[(*si, si + 1)] = 1.0;
                    if let Port::Node(a) = e.a {
                        j[(si + 1, a)] += r.d_ddp;
                    }
                    if let Port::Node(b) = e.b {
                        j[(si + 1, b)] -= r.d_ddp;
                    }
                    j[(si + 1, *si)] = r.d_ds;
                    j[(si + 1, si + 1)] = r.d_dsdot;
                }
            }
        }

        // Commanded lags (components::lag::rate).
        for (k, l) in self.lags.iter().enumerate() {
            let si = self.lag_state(k);
            let r = lag::rate(l.omega, l.zeta, l.command, y[si], y[si + 1]);
            f[si] = r.ds_dt;
            f[si + 1] = r.dsdot_dt;
            if let Some(ft) = ft.as_deref_mut() {
                ft[si] = 0.0;
                ft[si + 1] = 0.0;
            }
            if let Some(j) = jac.as_deref_mut() {
                j[(si, si + 1)] = 1.0;
                j[(si + 1, si)] = r.d_ds;
                j[(si + 1, si + 1)] = r.d_dsdot;
            }
        }

        if let Some(q) = quad {
            for (ei, e) in self.elements.iter().enumerate() {
                let dp = self.pressure(y, e.a) - self.pressure(y, e.b);
                let p_e = s.flows[ei].q * dp;
                let input = match &e.kind {
                    ElementKind::Pump { displacement, .. } => {
                        let r = self.ripple_of(ei, t).map_or(1.0, |(r, _)| r);
                        displacement * r * self.pump_speed * dp
                    }
                    ElementKind::VariablePump { lag, params } => {
                        variable_pump::flows(params, y[self.lag_state(*lag)], dp).theoretical * dp
                    }
                    ElementKind::MotorPump { lag, params } => params.displacement * y[self.lag_state(*lag)] * dp,
                    ElementKind::FlowSource { .. } => -p_e,
                    _ => 0.0,
                };
                q.input_power[ei] = input;
                q.element_loss[ei] = p_e + input;
                q.element_flow[ei] = s.flows[ei].q;
                q.pump_power[ei] = if let ElementKind::Pump { .. } = e.kind {
                    // Delivered flow −q against the pressure rise p_a − p_b.
                    -s.flows[ei].q * (self.pressure(y, e.a) - self.pressure(y, e.b))
                } else {
                    0.0
                };
            }
            q.rod_power = f_h * v_eff;
        }
    }

    /// Flow partial with respect to a lag state `si` into the Jacobian's node rows.
    #[inline]
    fn push_state_partial(&self, e: &Element, si: usize, dq: f64, want_jac: bool, s: &mut Scratch, ei: usize) {
        s.flow_ds[ei] = dq;
        if want_jac && dq != 0.0 {
            if let Port::Node(i) = e.a {
                s.dq_ds.push((i, si, -dq));
            }
            if let Port::Node(i) = e.b {
                s.dq_ds.push((i, si, dq));
            }
        }
    }

    /// Gradients of the volume quadratures at (y, f), using the element derivatives of
    /// the last [`Network::eval`] call, which must have been at y with a Jacobian.
    pub fn quadrature_gradient(&self, y: &[f64], f: &[f64], s: &Scratch, g: &mut QuadratureGradient) {
        let n = self.nodes.len();
        let idx = |p: Port| match p {
            Port::Node(i) => Some(i),
            Port::Boundary(_) => None,
        };
        g.element.clear();
        g.element_dt.clear();
        for (ei, e) in self.elements.iter().enumerate() {
            let fl = s.flows[ei];
            let mut row = [(0usize, 0.0); 3];
            if let Some(a) = idx(e.a) {
                row[0] = (a, fl.dq_dpa);
            }
            if let Some(b) = idx(e.b) {
                row[1] = (b, fl.dq_dpb);
            }
            if let ElementKind::Check { state: Some(si), .. } = e.kind {
                row[2] = (si, s.flow_ds[ei]);
            }
            g.element.push(row);
            g.element_dt.push(s.flow_dt[ei]);
        }
        let x = self.rod_x(y);
        let free = self.rod.is_some() && self.stop == StopState::Free;
        g.comp_scale.resize(n, 0.0);
        g.comp_dp.resize(n, 0.0);
        g.comp_dx.resize(n, 0.0);
        g.disp_dv.resize(n, 0.0);
        for i in 0..n {
            let (vol, dvdx) = self.nodes[i].volume.at(x);
            let (beta, dbeta) = self.bulk_modulus(y[i]);
            g.comp_scale[i] = vol / beta;
            g.comp_dp[i] = -vol * dbeta / (beta * beta) * f[i];
            g.comp_dx[i] = if free { dvdx / beta * f[i] } else { 0.0 };
            g.disp_dv[i] = if free { dvdx } else { 0.0 };
        }
        g.x_index = self.rod_index();
    }

    /// Apply discrete updates after an accepted step: cavitation floor, poppet stops,
    /// friction direction. Returns true if a node was held at the vapour pressure.
    pub fn project(&mut self, y: &mut [f64]) -> bool {
        let mut cavitating = false;
        let pv = self.fluid.vapour_pressure;
        for p in y.iter_mut().take(self.nodes.len()) {
            if *p <= pv {
                *p = pv;
                cavitating = true;
            }
        }
        for e in &self.elements {
            if let ElementKind::Check { state: Some(si), .. } = e.kind {
                if y[si] <= 0.0 {
                    y[si] = 0.0;
                    y[si + 1] = y[si + 1].max(0.0);
                } else if y[si] >= 1.0 {
                    y[si] = 1.0;
                    y[si + 1] = y[si + 1].min(0.0);
                }
                if y[si + 1].abs() < 1e-12 {
                    y[si + 1] = 0.0;
                }
            }
        }
        if let Some(ri) = self.rod_index() {
            let v = y[ri + 1];
            if v > 0.0 {
                self.last_positive = true;
            } else if v < 0.0 {
                self.last_positive = false;
            }
        }
        cavitating
    }

    /// Release the rod from a stop when the net force pulls it back into the stroke.
    pub fn update_stop(&mut self, y: &[f64]) {
        if self.stop == StopState::Free {
            return;
        }
        let (Some(rc), Some(ri)) = (&self.rod, self.rod_index()) else { return };
        let f_h = self.hydraulic_force(y);
        if rc.rod.leaves_stop(self.stop, y[ri + 2], f_h, self.load_force, self.last_positive) {
            self.stop = StopState::Free;
        }
    }

    /// Earliest valve breakpoint after t.
    pub fn next_breakpoint(&self, t: f64) -> Option<f64> {
        self.valves.iter().filter_map(|v| v.next_breakpoint(t)).min_by(|a, b| a.total_cmp(b))
    }

    /// Apply valve edges due at t.
    pub fn advance_valves(&mut self, t: f64) {
        for v in &mut self.valves {
            v.advance_to(t);
        }
    }
}
