//! Stiff integrator for the hydraulic network.
//!
//! Method: ROS2, the two-stage, second-order, L-stable linearly implicit Rosenbrock
//! (W-)method of Verwer, Spee, Blom and Hundsdorfer (1999), `γ = 1 + 1/√2`:
//!
//! ```text
//! (I − γhJ)·k1 = f(t, y) + γh·f_t
//! (I − γhJ)·k2 = f(t + h, y + h·k1) − 2·k1 − γh·f_t
//! y⁺ = y + 1.5h·k1 + 0.5h·k2,      error estimate 0.5h·(k1 + k2)
//! ```
//!
//! Why this method (measured with `model-bench`, see the README): the network is
//! stiff (β/V with V ≈ 1e-5 m³ and orifices near zero pressure drop give time
//! constants of microseconds) but small (≈ 11 states), so one Jacobian and one LU
//! per step is cheap, and L-stability damps the fast pressure modes at steps set by
//! the slow mechanics; ROS2 keeps order two even with an inexact Jacobian, which
//! matters at the kinks of check and relief valves. Steps are adaptive and end
//! exactly at every *breakpoint* (a valve edge taking effect, a closing element
//! reaching its end, the caller's tick), so command discontinuities are never
//! stepped over. Rod contact with an end stop is located by bisection of the step
//! and the rod is then held at the stop exactly.
//!
//! Alongside the state the integrator accumulates quadratures (element flows, node
//! compression and displacement, pump and rod power) with the same stage values, so
//! the volume balance of every node closes to round-off (see the conservation test).

use crate::components::rod::StopState;
use crate::network::{Network, Quadrature, QuadratureGradient, Scratch};
use nalgebra::{DMatrix, DVector};

const GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;
/// Steps an LU factorisation may be reused for.
const MAX_LU_AGE: u32 = 8;

/// Accuracy and step limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// Relative tolerance; absolute tolerances are `rtol × typical magnitude` of each
    /// state (1 bar for pressures, 1 mm, 10 mm/s, 10 µm for the rod).
    pub rtol: f64,
    /// Largest step [s].
    pub h_max: f64,
    /// Smallest step before the integrator gives up [s].
    pub h_min: f64,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions { rtol: 2e-4, h_max: 1e-3, h_min: 1e-12 }
    }
}

/// Work counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolverStats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (error too large, non-finite values, end-stop bisection).
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Jacobian evaluations and LU factorisations (fewer than steps: reused while
    /// the step size is unchanged in quiet stretches).
    pub jacobians: u64,
    /// End-stop contacts.
    pub stop_contacts: u64,
}

/// Why integration stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum SolverError {
    /// The step fell below `h_min` at time t.
    StepTooSmall {
        /// Simulated time [s].
        t: f64,
    },
    /// The iteration matrix was singular at time t.
    Singular {
        /// Simulated time [s].
        t: f64,
    },
    /// [`MAX_REJECTIONS`] steps in a row were rejected at time t without the step
    /// size falling below `h_min` (a discrete decision repeating itself).
    Stalled {
        /// Simulated time [s].
        t: f64,
    },
}

/// Rejected steps in a row at one time after which the integrator gives up rather
/// than spin (a healthy step is rejected a few times, a valve edge some tens).
pub const MAX_REJECTIONS: u32 = 10_000;

impl std::fmt::Display for SolverError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SolverError::StepTooSmall { t } => write!(f, "integration step fell below its minimum at t = {t:.6} s"),
            SolverError::Singular { t } => write!(f, "singular iteration matrix at t = {t:.6} s"),
            SolverError::Stalled { t } => {
                write!(f, "{MAX_REJECTIONS} steps in a row rejected at t = {t:.6} s (the integration does not advance)")
            }
        }
    }
}

impl std::error::Error for SolverError {}

/// Integrator state: time, state vector, step size, accumulated quadratures.
#[derive(Debug, Clone)]
pub struct Integrator {
    /// Current time [s].
    pub t: f64,
    /// Current state.
    pub y: Vec<f64>,
    /// Options.
    pub opts: SolverOptions,
    /// Work counters.
    pub stats: SolverStats,
    /// Time integrals of the quadrature integrands since the start.
    pub integrals: Quadrature,
    /// True while some node is held at the vapour pressure.
    pub cavitating: bool,
    /// Integrate the volume quadratures (element flows, node compression and
    /// displacement) as part of the Rosenbrock system, with their Jacobian rows, so
    /// every node's volume balance closes to round-off. Off by default: it costs a
    /// matrix-vector product per stage. Energy is always integrated (trapezoidal).
    pub track_volumes: bool,
    grad: QuadratureGradient,
    jk: DVector<f64>,
    h: f64,
    /// Time at which the rod was last put on an end stop: it is not released at that
    /// same instant. (Released there, a rod whose bristles still carry the force that
    /// pressed it on the stop can fall straight back: the contact, the release and the
    /// rejected step would repeat forever at one time.)
    contact_t: f64,
    atol: Vec<f64>,
    /// LU of the iteration matrix and the step size it was built for, reused while
    /// the step size and the circuit's discrete state are unchanged (ROS2 keeps its
    /// order with an inexact Jacobian).
    lu: Option<(nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>, f64)>,
    lu_age: u32,
    last_err: f64,
    scratch: Scratch,
    jac: DMatrix<f64>,
    f0: Vec<f64>,
    f1: Vec<f64>,
    ft: Vec<f64>,
    y1: Vec<f64>,
    y_new: Vec<f64>,
    k1: DVector<f64>,
    k2: DVector<f64>,
    q1: Quadrature,
    q2: Quadrature,
}

impl Integrator {
    /// Start at time `t0` from state `y0`.
    pub fn new(net: &Network, t0: f64, y0: Vec<f64>, opts: SolverOptions) -> Integrator {
        let n = net.state_len();
        assert_eq!(y0.len(), n, "initial state has the wrong length");
        let atol = net.state_scales().iter().map(|s| s * opts.rtol).collect();
        Integrator {
            t: t0,
            y: y0,
            opts,
            stats: SolverStats::default(),
            integrals: net.quadrature(),
            cavitating: false,
            contact_t: f64::NAN,
            track_volumes: false,
            grad: QuadratureGradient::default(),
            jk: DVector::zeros(n),
            h: opts.h_max.min(1e-5),
            atol,
            lu: None,
            lu_age: 0,
            last_err: 1.0,
            scratch: net.scratch(),
            jac: DMatrix::zeros(n, n),
            f0: vec![0.0; n],
            f1: vec![0.0; n],
            ft: vec![0.0; n],
            y1: vec![0.0; n],
            y_new: vec![0.0; n],
            k1: DVector::zeros(n),
            k2: DVector::zeros(n),
            q1: net.quadrature(),
            q2: net.quadrature(),
        }
    }

    /// Integrate to `t_end` exactly, stopping at every valve breakpoint on the way.
    pub fn advance(&mut self, net: &mut Network, t_end: f64) -> Result<(), SolverError> {
        while self.t < t_end {
            self.step_toward(net, t_end)?;
        }
        net.advance_valves(self.t);
        Ok(())
    }

    /// One accepted step toward `t_end` (it may end on `t_end` or on a valve edge before
    /// it), the valves brought to the new time: for callers that follow the solution
    /// between output points (the virtual rig's transmitters integrate their lag over
    /// the solver's own steps). [`Integrator::advance`] is a loop of these.
    pub fn step_toward(&mut self, net: &mut Network, t_end: f64) -> Result<(), SolverError> {
        let mut rejected = 0;
        while self.t < t_end {
            net.advance_valves(self.t);
            if self.t != self.contact_t {
                net.update_stop(&self.y);
            }
            let bp = net.next_breakpoint(self.t).map_or(t_end, |b| b.min(t_end));
            let mut h = self.h.min(self.opts.h_max);
            let remaining = bp - self.t;
            // Land exactly on the breakpoint; avoid a sliver step just before it.
            if h >= remaining * 0.999 {
                h = remaining;
            } else if h > 0.5 * remaining {
                h = 0.5 * remaining;
            }
            let hit_bp = h == remaining;
            if bp < t_end {
                // A valve edge ends this step: the Jacobian changes after it.
                self.lu_age = u32::MAX;
            }
            let (accepted, h_next) = self.try_step(net, h)?;
            self.h = h_next;
            if accepted {
                if hit_bp {
                    self.t = bp;
                }
                net.advance_valves(self.t);
                return Ok(());
            }
            if self.h < self.opts.h_min {
                return Err(SolverError::StepTooSmall { t: self.t });
            }
            rejected += 1;
            if rejected >= MAX_REJECTIONS {
                return Err(SolverError::Stalled { t: self.t });
            }
        }
        Ok(())
    }

    /// One attempted step of size h. Returns (accepted, next step size).
    fn try_step(&mut self, net: &mut Network, h: f64) -> Result<(bool, f64), SolverError> {
        let n = self.y.len();
        let t = self.t;
        let gh = GAMMA * h;
        // Reuse the factorisation in quiet stretches: same step, recent, small error.
        let reuse = matches!(&self.lu, Some((_, hl)) if (*hl - h).abs() <= 1e-6 * h)
            && self.lu_age < MAX_LU_AGE
            && self.last_err < 0.3;
        if reuse {
            net.eval(t, &self.y, &mut self.f0, None, Some(&mut self.ft), Some(&mut self.q1), &mut self.scratch);
            self.lu_age += 1;
        } else {
            net.eval(
                t,
                &self.y,
                &mut self.f0,
                Some(&mut self.jac),
                Some(&mut self.ft),
                Some(&mut self.q1),
                &mut self.scratch,
            );
            self.stats.jacobians += 1;
            if self.track_volumes {
                net.quadrature_gradient(&self.y, &self.f0, &self.scratch, &mut self.grad);
            }
            // A linearly implicit step cannot follow a fast *growing* mode (a node
            // refilling from the vapour pressure: β_eff rises with p): with hλ ≫ 1 it
            // would step the wrong way. Keep hλ small for positive diagonal entries.
            let lambda = (0..n).map(|i| self.jac[(i, i)]).fold(0.0, f64::max);
            if gh * lambda > 0.5 && h > self.opts.h_min * 2.0 {
                self.stats.rejected += 1;
                self.lu_age = u32::MAX;
                // Retry below the limit, not on it: a step of exactly 0.5/(γλ) can
                // round to just above it and be rejected again, forever.
                return Ok((false, (0.45 / (GAMMA * lambda)).max(self.opts.h_min * 2.0)));
            }
            let mut w = -gh * &self.jac;
            for i in 0..n {
                w[(i, i)] += 1.0;
            }
            self.lu = Some((w.lu(), h));
            self.lu_age = 0;
        }
        self.stats.rhs_evals += 1;
        let lu = &self.lu.as_ref().expect("factorised").0;
        for i in 0..n {
            self.k1[i] = self.f0[i] + gh * self.ft[i];
        }
        if !lu.solve_mut(&mut self.k1) {
            return Err(SolverError::Singular { t });
        }
        for i in 0..n {
            self.y1[i] = self.y[i] + h * self.k1[i];
        }
        net.eval(t + h, &self.y1, &mut self.f1, None, None, Some(&mut self.q2), &mut self.scratch);
        self.stats.rhs_evals += 1;
        for i in 0..n {
            self.k2[i] = self.f1[i] - 2.0 * self.k1[i] - gh * self.ft[i];
        }
        lu.solve_mut(&mut self.k2);
        let mut err2 = 0.0;
        let mut finite = true;
        for i in 0..n {
            let yn = self.y[i] + h * (1.5 * self.k1[i] + 0.5 * self.k2[i]);
            finite &= yn.is_finite();
            self.y_new[i] = yn;
            let e = 0.5 * h * (self.k1[i] + self.k2[i]);
            let sc = self.atol[i] + self.opts.rtol * self.y[i].abs().max(yn.abs());
            err2 += (e / sc) * (e / sc);
        }
        let err = (err2 / n as f64).sqrt();
        self.last_err = if err.is_finite() { err } else { f64::INFINITY };
        if !finite || !err.is_finite() {
            self.stats.rejected += 1;
            return Ok((false, h * 0.25));
        }
        let fac = if err > 0.0 { 0.9 * err.powf(-0.5) } else { 5.0 };
        if err > 1.0 && h > self.opts.h_min {
            self.stats.rejected += 1;
            return Ok((false, h * fac.clamp(0.1, 0.9)));
        }

        // End stops: locate the contact before accepting a step that crosses one.
        if let (Some(ri), Some(rc)) = (net.rod_index(), net.rod.as_ref()) {
            if net.stop == StopState::Free {
                let l = rc.rod.stroke;
                let (x0, x1) = (self.y[ri], self.y_new[ri]);
                let bound = if x1 < 0.0 {
                    Some((0.0, StopState::AtRetracted))
                } else if x1 > l {
                    Some((l, StopState::AtExtended))
                } else {
                    None
                };
                if let Some((b, state)) = bound {
                    let gap = (x0 - b).abs();
                    if gap < 1e-9 || h < 1e-9 {
                        // Contact now: hold the rod at the stop (inelastic).
                        self.y[ri] = b;
                        self.y[ri + 1] = 0.0;
                        net.stop = state;
                        self.contact_t = self.t;
                        self.stats.stop_contacts += 1;
                        return Ok((false, h.max(1e-7)));
                    }
                    self.stats.rejected += 1;
                    let theta = gap / (x0 - x1).abs();
                    return Ok((false, (h * theta * 0.999).max(1e-10)));
                }
            }
        }

        // Accept.
        if self.track_volumes {
            self.integrate_volumes(h);
        } else {
            self.integrals.add_scaled(0.5 * h, &self.q1);
            self.integrals.add_scaled(0.5 * h, &self.q2);
        }
        std::mem::swap(&mut self.y, &mut self.y_new);
        self.t = t + h;
        self.cavitating = net.project(&mut self.y);
        self.stats.steps += 1;
        Ok((true, h * fac.clamp(0.2, 5.0)))
    }

    /// Volume quadratures as extra rows of the Rosenbrock system: their stage values
    /// are `k_w = g + γh·(g_t + G·k_y)` (the block-triangular solve of the augmented
    /// iteration matrix), so linear invariants between state and quadratures hold.
    fn integrate_volumes(&mut self, h: f64) {
        let gh = GAMMA * h;
        let g = &self.grad;
        let dot = |row: &[(usize, f64); 3], k: &DVector<f64>| row.iter().map(|&(i, d)| d * k[i]).sum::<f64>();
        for e in 0..g.element.len() {
            let k1 = self.q1.element_flow[e] + gh * g.element_dt[e] + gh * dot(&g.element[e], &self.k1);
            let k2 = self.q2.element_flow[e] - 2.0 * k1 - gh * g.element_dt[e] + gh * dot(&g.element[e], &self.k2);
            self.integrals.element_flow[e] += h * (1.5 * k1 + 0.5 * k2);
        }
        let xi = g.x_index;
        let Integrator { k1, k2, jac, jk, ft, q1, q2, .. } = self;
        for (stage, k) in [(1, &*k1), (2, &*k2)] {
            jk.gemv(1.0, jac, k, 0.0);
            for i in 0..g.comp_scale.len() {
                let kx = xi.map_or(0.0, |x| k[x]);
                let kv = xi.map_or(0.0, |x| k[x + 1]);
                let gk_c = g.comp_scale[i] * jk[i] + g.comp_dp[i] * k[i] + g.comp_dx[i] * kx;
                let gk_d = g.disp_dv[i] * kv;
                let ft_c = g.comp_scale[i] * ft[i];
                if stage == 1 {
                    q1.node_compression[i] += gh * (ft_c + gk_c);
                    q1.node_displacement[i] += gh * gk_d;
                } else {
                    // k2 = g(y1) − 2·k1 − γh·g_t + γh·G·k2 (k1 already stored in q1).
                    q2.node_compression[i] += -2.0 * q1.node_compression[i] - gh * ft_c + gh * gk_c;
                    q2.node_displacement[i] += -2.0 * q1.node_displacement[i] + gh * gk_d;
                }
            }
        }
        for i in 0..g.comp_scale.len() {
            self.integrals.node_compression[i] +=
                h * (1.5 * self.q1.node_compression[i] + 0.5 * self.q2.node_compression[i]);
            self.integrals.node_displacement[i] +=
                h * (1.5 * self.q1.node_displacement[i] + 0.5 * self.q2.node_displacement[i]);
        }
        let e = 0.5 * h;
        for i in 0..self.q1.pump_power.len() {
            self.integrals.pump_power[i] += e * (self.q1.pump_power[i] + self.q2.pump_power[i]);
        }
        self.integrals.rod_power += e * (self.q1.rod_power + self.q2.rod_power);
    }
}

/// Classical explicit Runge–Kutta (RK4) at a fixed step, the baseline `model-bench`
/// measures ROS2 against: it needs steps below the stability limit of the fastest
/// pressure mode (microseconds), which is why the stiff method is used. Valve
/// breakpoints are honoured; end-stop contacts are not handled (use the benchmark's
/// experiments, which stay inside the stroke).
pub fn rk4_advance(net: &mut Network, t: &mut f64, y: &mut [f64], t_end: f64, h: f64) -> Result<(), SolverError> {
    let n = y.len();
    let mut s = net.scratch();
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    while *t < t_end {
        net.advance_valves(*t);
        let bp = net.next_breakpoint(*t).map_or(t_end, |b| b.min(t_end));
        let hh = h.min(bp - *t);
        net.eval(*t, y, &mut k1, None, None, None, &mut s);
        for i in 0..n {
            tmp[i] = y[i] + 0.5 * hh * k1[i];
        }
        net.eval(*t + 0.5 * hh, &tmp, &mut k2, None, None, None, &mut s);
        for i in 0..n {
            tmp[i] = y[i] + 0.5 * hh * k2[i];
        }
        net.eval(*t + 0.5 * hh, &tmp, &mut k3, None, None, None, &mut s);
        for i in 0..n {
            tmp[i] = y[i] + hh * k3[i];
        }
        net.eval(*t + hh, &tmp, &mut k4, None, None, None, &mut s);
        let mut finite = true;
        for i in 0..n {
            y[i] += hh / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            finite &= y[i].is_finite();
        }
        if !finite {
            return Err(SolverError::StepTooSmall { t: *t });
        }
        *t = if hh == bp - *t { bp } else { *t + hh };
        net.project(y);
    }
    net.advance_valves(*t);
    Ok(())
}
