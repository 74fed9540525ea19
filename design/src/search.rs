//! The global search (multi-start Nelder–Mead over the bounds, then a polish) and the
//! baseline it must beat (one local start from the source's starting point).
//!
//! The objective is non-smooth (a sort and absolute values) and has many local
//! minima: the source's single local run stops in the first one. Here the unit cube
//! of the free variables is covered by a Latin hypercube of starts (seeded, so a run
//! is reproducible); each start runs argmin's Nelder–Mead; the best few results are
//! then polished by restarting Nelder–Mead with ever smaller simplices, which frees
//! a simplex that collapsed on a kink of the objective.

use crate::error::{DesignError, Result};
use crate::problem::Problem;
use argmin::core::{CostFunction, Error as ArgminError, Executor, State};
use argmin::solver::neldermead::NelderMead;
use model::velocity_set::VelocityEntry;
use nalgebra::SVector;
use std::cell::RefCell;

/// Settings of the global search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchOptions {
    /// Seed of the Latin hypercube of starts.
    pub seed: u64,
    /// Number of starts.
    pub starts: usize,
    /// Nelder–Mead iterations per start (and per polish restart).
    pub iterations: u64,
    /// How many of the best starts are polished.
    pub polished: usize,
}

impl Default for SearchOptions {
    fn default() -> SearchOptions {
        SearchOptions { seed: 1, starts: 64, iterations: 400, polished: 6 }
    }
}

/// Initial simplex size (unit-cube edge) of a start and of the baseline.
pub const START_STEP: f64 = 0.1;
/// Simplex sizes of the polish restarts.
const POLISH_STEPS: [f64; 5] = [0.03, 0.01, 0.003, 0.001, 0.0003];

/// Result of a search: the best point and the work it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    /// Best point of the unit cube.
    pub u: Vec<f64>,
    /// Objective there (e_t; no penalty inside the cube) [m/s].
    pub cost: f64,
    /// Objective evaluations.
    pub evaluations: u64,
    /// Local runs made.
    pub runs: usize,
}

/// The objective as an argmin cost function over an `N`-vector, with its own
/// velocity-set buffer (allocated once per local run, reused by every evaluation).
struct Cost<'p, const N: usize> {
    problem: &'p Problem,
    buf: RefCell<Vec<VelocityEntry>>,
}

impl<const N: usize> CostFunction for Cost<'_, N> {
    type Param = SVector<f64, N>;
    type Output = f64;

    fn cost(&self, p: &Self::Param) -> std::result::Result<f64, ArgminError> {
        Ok(self.problem.cost(p.as_slice(), &mut self.buf.borrow_mut()))
    }
}

fn nelder_mead<const N: usize>(problem: &Problem, u0: &[f64], step: f64, iterations: u64) -> Result<Found> {
    let x0 = SVector::<f64, N>::from_column_slice(u0);
    let mut simplex = vec![x0];
    for i in 0..N {
        let mut x = x0;
        x[i] += if x0[i] + step <= 1.0 { step } else { -step };
        simplex.push(x);
    }
    let fail = |e: ArgminError| DesignError::Failed(format!("Nelder–Mead failed: {e}"));
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-13).map_err(fail)?;
    let cost = Cost::<N> { problem, buf: RefCell::new(Vec::with_capacity(problem.desired.len())) };
    let res = Executor::new(cost, solver).configure(|s| s.max_iters(iterations)).run().map_err(fail)?;
    let st = res.state();
    let best = st.get_best_param().copied().unwrap_or(x0);
    let evaluations = res.problem().counts.get("cost_count").copied().unwrap_or(0);
    Ok(Found { u: best.as_slice().to_vec(), cost: st.get_best_cost(), evaluations, runs: 1 })
}

/// One local Nelder–Mead run from `u0` with an initial simplex of edge `step`.
pub fn local(problem: &Problem, u0: &[f64], step: f64, iterations: u64) -> Result<Found> {
    match problem.dim() {
        3 => nelder_mead::<3>(problem, u0, step, iterations),
        4 => nelder_mead::<4>(problem, u0, step, iterations),
        n => Err(DesignError::Failed(format!("no search for {n} free variables"))),
    }
}

/// The source's method: one local (here gradient-free) start from its starting
/// point, A_D at its lower bound and D = 1, 2, 3 cm³/rev.
pub fn baseline(problem: &Problem, iterations: u64) -> Result<Found> {
    let a_d = match problem.geometry {
        crate::problem::Geometry::Sized { a_d, .. } => a_d.0,
        crate::problem::Geometry::Fixed(a) => a[3],
    };
    let u0 = problem.point(a_d, [1e-6, 2e-6, 3e-6]);
    local(problem, &u0, START_STEP, iterations)
}

/// SplitMix64: a small, fixed generator, so a seed gives the same starts everywhere.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn below(&mut self, n: usize) -> usize {
        ((self.next() * n as f64) as usize).min(n - 1)
    }
}

/// `n` points of a Latin hypercube in `[0, 1]^dim`: each coordinate takes every one
/// of `n` equal strata exactly once.
pub fn latin_hypercube(n: usize, dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix(seed);
    let mut pts = vec![vec![0.0; dim]; n];
    for j in 0..dim {
        let mut perm: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            perm.swap(i, rng.below(i + 1));
        }
        for (i, p) in pts.iter_mut().enumerate() {
            p[j] = (perm[i] as f64 + rng.next()) / n as f64;
        }
    }
    pts
}

/// The global search: every start of a Latin hypercube, then the polish of the best.
pub fn global(problem: &Problem, opts: &SearchOptions) -> Result<Found> {
    let mut runs = Vec::with_capacity(opts.starts);
    let mut evaluations = 0;
    for u0 in latin_hypercube(opts.starts.max(1), problem.dim(), opts.seed) {
        let f = local(problem, &u0, START_STEP, opts.iterations)?;
        evaluations += f.evaluations;
        runs.push(f);
    }
    runs.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    let mut best: Option<Found> = None;
    let mut n_runs = runs.len();
    for r in runs.into_iter().take(opts.polished.max(1)) {
        let mut cur = r;
        // Restart with shrinking simplices until a whole round improves nothing.
        for _round in 0..4 {
            let before = cur.cost;
            for step in POLISH_STEPS {
                let f = local(problem, &cur.u, step, opts.iterations)?;
                evaluations += f.evaluations;
                n_runs += 1;
                if f.cost < cur.cost {
                    cur = Found { evaluations: 0, runs: 0, ..f };
                }
            }
            if cur.cost >= before * (1.0 - 1e-12) {
                break;
            }
        }
        if best.as_ref().is_none_or(|b| cur.cost < b.cost) {
            best = Some(cur);
        }
    }
    let best = best.expect("at least one start");
    // Report the clamped point: the penalty makes the optimum lie inside anyway.
    let u = best.u.iter().map(|t| t.clamp(0.0, 1.0)).collect();
    Ok(Found { u, cost: best.cost, evaluations, runs: n_runs })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::{Actuator, Geometry};

    #[test]
    fn latin_hypercube_fills_every_stratum() {
        let pts = latin_hypercube(10, 3, 7);
        for j in 0..3 {
            let mut strata: Vec<usize> = pts.iter().map(|p| (p[j] * 10.0) as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
        assert_eq!(pts, latin_hypercube(10, 3, 7));
        assert_ne!(pts, latin_hypercube(10, 3, 8));
    }

    #[test]
    fn recovers_a_reachable_design_exactly() {
        // Desired = the velocity set of a known actuator: the optimum is e_t = 0.
        let areas = [15.44e-4, 11.02e-4, 7.07e-4, 13.44e-4];
        let truth = Actuator { areas, displacements: [2.5e-6, 4e-6, 6e-6], speed: 10.0 };
        let desired: Vec<f64> = truth.velocity_set().iter().map(|e| e.velocity).collect();
        let p = Problem::new(Geometry::Fixed(areas), 10.0, (0.1e-6, 30e-6), desired);
        let opts = SearchOptions { starts: 16, ..SearchOptions::default() };
        let f = global(&p, &opts).unwrap();
        let act = p.actuator(&f.u);
        assert!(f.cost < 1e-6, "e_t {}", f.cost);
        for (d, t) in act.displacements.iter().zip(truth.displacements) {
            assert!((d - t).abs() < 1e-9, "{d} vs {t}");
        }
        let base = baseline(&p, opts.iterations).unwrap();
        assert!(f.cost <= base.cost);
    }
}
