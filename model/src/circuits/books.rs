//! Energy books of a circuit (MODEL.md §5 and §8), from the quadratures the solver
//! integrates alongside the state ([`crate::network::Quadrature`]):
//!
//! ```text
//! E_in    = ∫ Σ_pumps q_th·Δp dt                (displacement power of the pumps)
//! E_out   = ∫ F_h·v dt
//! E_loss  = ∫ Σ_elements P_e dt                 (P_e = q·(p_a − p_b); pumps: q_leak·Δp)
//! ΔE_comp = ∫ Σ_nodes (p − p_r)·V/β_eff·dp/dt dt
//! W_r     = p_r·Σ_nodes ΔV                      (work of the reservoir on swept volume)
//! ```
//!
//! With every boundary of the circuit at the reservoir pressure `p_r`, the node balances
//! `Σq = V/β·ṗ + dV/dt` multiplied by `p − p_r` and summed give
//! `E_in = E_out + E_loss + ΔE_comp − W_r` exactly (up to the quadrature error): the
//! residual [`Books::residual`] tests the accounting. `W_r` vanishes for a symmetric
//! cylinder and for a rod that ends where it started. The kinetic energy `½Mv²` is
//! part of `E_out` (the rod's); it is reported for information.

use crate::network::{ElementKind, Network, Quadrature};
use crate::solver::Integrator;

/// Where energy is dissipated.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Losses {
    /// Servo-valve internal leakage (supply → return) [J].
    pub servo_valve_leakage: f64,
    /// Pump internal leakage [J].
    pub pump_leakage: f64,
    /// Throttling in valves: seat valves, servo metering edges, fixed orifices [J].
    pub valve_throttling: f64,
    /// Relief valves [J].
    pub relief: f64,
    /// Check valves [J].
    pub check_valves: f64,
    /// Cylinder internal leakage between chambers [J].
    pub cylinder_leakage: f64,
}

impl Losses {
    /// Sum of the losses [J].
    pub fn total(&self) -> f64 {
        self.servo_valve_leakage
            + self.pump_leakage
            + self.valve_throttling
            + self.relief
            + self.check_valves
            + self.cylinder_leakage
    }
}

/// The energy books of a run [J].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Books {
    /// E_in: displacement power of the pumps, integrated.
    pub e_in: f64,
    /// E_out = ∫ F_h·v dt.
    pub e_out: f64,
    /// Losses by where they happen.
    pub losses: Losses,
    /// Change in compression energy of the nodes (relative to p_r).
    pub stored_compression: f64,
    /// Change in kinetic energy of the rod (inside E_out).
    pub stored_kinetic: f64,
    /// Work of the reservoir pressure on the swept volume, p_r·ΣΔV.
    pub reservoir_work: f64,
}

impl Books {
    /// E_in − E_out − Σ losses − ΔE_comp + W_r (zero up to the quadrature error).
    pub fn residual(&self) -> f64 {
        self.e_in - self.e_out - self.losses.total() - self.stored_compression + self.reservoir_work
    }

    /// The totals as the DEHA's energy accounting states them.
    pub fn energy(&self) -> crate::energy::Energy {
        crate::energy::Energy { e_in: self.e_in, e_out: self.e_out }
    }

    /// E_diss = E_in − E_out.
    pub fn e_diss(&self) -> f64 {
        self.energy().e_diss()
    }

    /// η = E_out/E_in (0 when nothing went in).
    pub fn efficiency(&self) -> f64 {
        self.energy().efficiency()
    }

    /// The books of a network's integrals; `kinetic` is ½M(v² − v0²).
    pub fn from_integrals(net: &Network, q: &Quadrature, kinetic: f64) -> Books {
        let mut l = Losses::default();
        for (e, &loss) in net.elements.iter().zip(&q.element_loss) {
            let slot = match e.kind {
                ElementKind::ServoLeak { .. } => &mut l.servo_valve_leakage,
                ElementKind::Pump { .. } | ElementKind::VariablePump { .. } | ElementKind::MotorPump { .. } => {
                    &mut l.pump_leakage
                }
                ElementKind::SeatValve { .. } | ElementKind::ServoEdge { .. } | ElementKind::Orifice { .. } => {
                    &mut l.valve_throttling
                }
                ElementKind::Relief { .. } => &mut l.relief,
                ElementKind::Check { .. } => &mut l.check_valves,
                ElementKind::Laminar { .. } => &mut l.cylinder_leakage,
                ElementKind::FlowSource { .. } => continue,
            };
            *slot += loss;
        }
        Books {
            e_in: q.input_power.iter().sum(),
            e_out: q.rod_power,
            losses: l,
            stored_compression: q.node_energy.iter().sum(),
            stored_kinetic: kinetic,
            reservoir_work: net.energy_reference * q.node_displacement.iter().sum::<f64>(),
        }
    }

    /// The books of an integrator's run so far on `net` (the rod started at rest).
    pub fn of(net: &Network, integ: &Integrator) -> Books {
        assert!(!integ.track_volumes, "the energy quadratures are integrated with track_volumes off");
        let kinetic = match (net.rod.as_ref(), net.rod_index()) {
            (Some(r), Some(i)) => 0.5 * r.rod.mass * integ.y[i + 1] * integ.y[i + 1],
            _ => 0.0,
        };
        Books::from_integrals(net, &integ.integrals, kinetic)
    }
}
