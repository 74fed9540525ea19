//! Nonlinear weighted least squares with a robust loss, on argmin's trust-region
//! solver, and the parameter covariance from the Jacobian at the optimum (nalgebra).
//!
//! Why this and not a Levenberg–Marquardt crate: argmin (asked for by the lab) has
//! no LM and no bounds, but its trust-region method with the dogleg step on the cost
//! ½‖r‖² and the Gauss–Newton Hessian JᵀJ *is* a trust-region Gauss–Newton — the
//! same family as LM, globally convergent from a rough start. Bounds are handled by
//! reparameterisation: the solver works on unbounded `u`, the model sees `θ = g(u)`
//! (e.g. `θ = exp(u)` for a positive parameter). On the friction tests this meets the
//! accuracy the issue asks for (the tests print the errors), so no second optimiser
//! is pulled in.
//!
//! The robust loss is Huber's, applied by iteratively reweighted least squares: each
//! outer iteration standardises the residuals by their weights and a MAD scale and
//! down-weights those beyond ±2.5, so one bad window cannot drag the curve.

use argmin::core::{CostFunction, Error as ArgminError, Executor, Gradient, Hessian, State};
use argmin::solver::trustregion::{Dogleg, TrustRegion};
use nalgebra::{DMatrix, DVector};

/// How a solver parameter maps to a model parameter (bounds by reparameterisation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Transform {
    /// Unbounded: θ = u.
    Free,
    /// Positive: θ = exp(u).
    Positive,
}

impl Transform {
    fn forward(self, u: f64) -> f64 {
        match self {
            Transform::Free => u,
            Transform::Positive => u.clamp(-700.0, 700.0).exp(),
        }
    }
    fn inverse(self, theta: f64) -> f64 {
        match self {
            Transform::Free => theta,
            Transform::Positive => theta.max(1e-300).ln(),
        }
    }
}

/// The result of a fit: parameters, their covariance and quality figures.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// Fitted model parameters θ.
    pub theta: Vec<f64>,
    /// Covariance of θ, scaled by the reduced χ² of the weighted residuals.
    pub cov: DMatrix<f64>,
    /// Standard errors √diag(cov).
    pub stderr: Vec<f64>,
    /// Final robust weights relative to the measurement weights (1 = full weight).
    pub robust_weights: Vec<f64>,
    /// Reduced χ² (weighted, robust weights included).
    pub chi2_red: f64,
    /// Residuals y − f(θ) of every point.
    pub residuals: Vec<f64>,
}

impl FitResult {
    /// Correlation coefficient of parameters i and j.
    pub fn correlation(&self, i: usize, j: usize) -> f64 {
        let d = (self.cov[(i, i)] * self.cov[(j, j)]).sqrt();
        if d > 0.0 {
            self.cov[(i, j)] / d
        } else {
            0.0
        }
    }
}

/// The least-squares problem as argmin sees it: whitened residuals in solver space.
struct Problem<'a, F: Fn(&[f64], f64) -> f64> {
    model: &'a F,
    x: &'a [f64],
    y: &'a [f64],
    w: Vec<f64>,
    transforms: &'a [Transform],
}

impl<F: Fn(&[f64], f64) -> f64> Problem<'_, F> {
    fn theta(&self, u: &DVector<f64>) -> Vec<f64> {
        u.iter().zip(self.transforms).map(|(&v, t)| t.forward(v)).collect()
    }
    fn residuals(&self, u: &DVector<f64>) -> DVector<f64> {
        let th = self.theta(u);
        DVector::from_fn(self.x.len(), |i, _| (self.y[i] - (self.model)(&th, self.x[i])) * self.w[i].sqrt())
    }
    /// Central-difference Jacobian of the whitened residuals with respect to `u`.
    fn jacobian(&self, u: &DVector<f64>) -> DMatrix<f64> {
        self.jacobian_with(u, |v| 1e-6 * (1.0 + v.abs()))
    }
    /// The same with the difference step `step(u_k)` of each parameter.
    fn jacobian_with(&self, u: &DVector<f64>, step: impl Fn(f64) -> f64) -> DMatrix<f64> {
        let n = self.x.len();
        let p = u.len();
        let mut j = DMatrix::zeros(n, p);
        for k in 0..p {
            let h = step(u[k]);
            let mut up = u.clone();
            up[k] += h;
            let mut dn = u.clone();
            dn[k] -= h;
            let (rp, rn) = (self.residuals(&up), self.residuals(&dn));
            for i in 0..n {
                j[(i, k)] = (rp[i] - rn[i]) / (2.0 * h);
            }
        }
        j
    }
}

impl<F: Fn(&[f64], f64) -> f64> CostFunction for Problem<'_, F> {
    type Param = DVector<f64>;
    type Output = f64;
    fn cost(&self, u: &Self::Param) -> Result<f64, ArgminError> {
        let r = self.residuals(u);
        let c = 0.5 * r.norm_squared();
        Ok(if c.is_finite() { c } else { f64::MAX })
    }
}

impl<F: Fn(&[f64], f64) -> f64> Gradient for Problem<'_, F> {
    type Param = DVector<f64>;
    type Gradient = DVector<f64>;
    fn gradient(&self, u: &Self::Param) -> Result<DVector<f64>, ArgminError> {
        let j = self.jacobian(u);
        Ok(j.transpose() * self.residuals(u))
    }
}

impl<F: Fn(&[f64], f64) -> f64> Hessian for Problem<'_, F> {
    type Param = DVector<f64>;
    type Hessian = DMatrix<f64>;
    fn hessian(&self, u: &Self::Param) -> Result<DMatrix<f64>, ArgminError> {
        let j = self.jacobian(u);
        // Gauss–Newton Hessian, with a tiny ridge so the dogleg's inverse exists even
        // where a parameter is momentarily unidentifiable.
        let mut h = j.transpose() * j;
        let scale = h.diagonal().max().max(1e-300);
        for k in 0..h.nrows() {
            h[(k, k)] += 1e-12 * scale;
        }
        Ok(h)
    }
}

fn solve<F: Fn(&[f64], f64) -> f64>(problem: Problem<'_, F>, u0: DVector<f64>) -> Result<DVector<f64>, String> {
    let solver = TrustRegion::new(Dogleg::new()).with_radius(1.0).map_err(|e| e.to_string())?;
    let res = Executor::new(problem, solver)
        .configure(|s| s.param(u0).max_iters(200))
        .run()
        .map_err(|e| format!("trust-region solver: {e}"))?;
    res.state().get_best_param().cloned().ok_or_else(|| "trust-region solver returned no parameters".to_string())
}

/// Fits `y ≈ model(θ, x)` with measurement weights `w` (1/σ²), starting from `theta0`.
/// Several starts may be given; the one with the lowest cost wins (the Stribeck
/// velocity in particular has local minima). Huber IRLS when `robust`.
pub fn fit<F: Fn(&[f64], f64) -> f64>(
    model: &F,
    x: &[f64],
    y: &[f64],
    w: &[f64],
    starts: &[Vec<f64>],
    transforms: &[Transform],
    robust: bool,
) -> Result<FitResult, String> {
    let n = x.len();
    let p = transforms.len();
    if n <= p {
        return Err(format!("{n} points for {p} parameters"));
    }
    let mut rw = vec![1.0; n];
    let mut best_u: Option<DVector<f64>> = None;
    let outer = if robust { 6 } else { 1 };
    for it in 0..outer {
        let weights: Vec<f64> = w.iter().zip(&rw).map(|(a, b)| a * b).collect();
        let mk = || Problem { model, x, y, w: weights.clone(), transforms };
        let mut cands: Vec<DVector<f64>> = Vec::new();
        if let Some(u) = &best_u {
            cands.push(u.clone());
        }
        if it == 0 {
            for s in starts {
                cands.push(DVector::from_iterator(p, s.iter().zip(transforms).map(|(&v, t)| t.inverse(v))));
            }
        }
        let mut best: Option<(f64, DVector<f64>)> = None;
        for u0 in cands {
            let Ok(u) = solve(mk(), u0) else { continue };
            let c = mk().cost(&u).unwrap_or(f64::MAX);
            if c.is_finite() && best.as_ref().is_none_or(|(bc, _)| c < *bc) {
                best = Some((c, u));
            }
        }
        let (_, u) = best.ok_or_else(|| "no start converged".to_string())?;
        best_u = Some(u.clone());
        if !robust {
            break;
        }
        // Re-weight: standardised residuals against a robust scale.
        let pr = mk();
        let th = pr.theta(&u);
        let z: Vec<f64> = (0..n).map(|i| (y[i] - model(&th, x[i])) * w[i].sqrt()).collect();
        let s = crate::stats::mad_sigma(&z).max(1e-300);
        let new: Vec<f64> = z.iter().map(|v| crate::stats::huber(v / s, 2.5)).collect();
        let change = new.iter().zip(&rw).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        rw = new;
        if change < 1e-3 && it > 0 {
            break;
        }
    }
    let u = best_u.ok_or_else(|| "no solution".to_string())?;
    let weights: Vec<f64> = w.iter().zip(&rw).map(|(a, b)| a * b).collect();
    let theta: Vec<f64> = u.iter().zip(transforms).map(|(&v, t)| t.forward(v)).collect();
    if theta.iter().any(|v| !v.is_finite()) {
        return Err("non-finite parameters".into());
    }
    // Covariance in model space: Jacobian with respect to θ itself (Free transforms).
    let free = vec![Transform::Free; p];
    let pr = Problem { model, x, y, w: weights.clone(), transforms: &free };
    let th = DVector::from_vec(theta.clone());
    let j = pr.jacobian_with(&th, |v| 1e-6 * v.abs().max(1e-9));
    let r = pr.residuals(&th);
    let chi2_red = r.norm_squared() / (n - p) as f64;
    let jtj = j.transpose() * &j;
    let inv =
        jtj.try_inverse().ok_or_else(|| "singular Jacobian at the optimum (parameters not determined)".to_string())?;
    let cov = inv * chi2_red;
    let stderr: Vec<f64> = (0..p).map(|k| cov[(k, k)].max(0.0).sqrt()).collect();
    let residuals = (0..n).map(|i| y[i] - model(&theta, x[i])).collect();
    Ok(FitResult { theta, cov, stderr, robust_weights: rw, chi2_red, residuals })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_an_exponential_and_downweights_an_outlier() {
        let model = |th: &[f64], x: f64| th[0] * (-x / th[1]).exp() + th[2];
        let x: Vec<f64> = (0..40).map(|i| i as f64 * 0.1).collect();
        let noise = |i: usize| (((i * 37) % 11) as f64 - 5.0) * 0.002;
        let mut y: Vec<f64> = x.iter().enumerate().map(|(i, &x)| model(&[3.0, 0.7, 1.0], x) + noise(i)).collect();
        y[20] += 1.0; // outlier
        let w = vec![1.0 / 0.004f64.powi(2); x.len()];
        let tr = [Transform::Positive, Transform::Positive, Transform::Free];
        let r = fit(&model, &x, &y, &w, &[vec![1.0, 2.0, 0.0]], &tr, true).unwrap();
        assert!((r.theta[0] - 3.0).abs() < 0.02, "{:?}", r.theta);
        assert!((r.theta[1] - 0.7).abs() < 0.01, "{:?}", r.theta);
        assert!(r.robust_weights[20] < 0.1, "outlier weight {}", r.robust_weights[20]);
        assert!(r.stderr.iter().all(|s| *s > 0.0 && s.is_finite()));
    }
}

/// Bounds, scales and the free mask of a [`levenberg_marquardt`] problem.
#[derive(Debug, Clone, Copy)]
pub struct LmProblem<'a> {
    /// Lower bounds.
    pub lower: &'a [f64],
    /// Upper bounds.
    pub upper: &'a [f64],
    /// Typical magnitude of each parameter (difference steps, damping scale).
    pub scale: &'a [f64],
    /// Which parameters move (the others stay at their start value).
    pub free: &'a [bool],
}

/// The result of [`levenberg_marquardt`].
#[derive(Debug, Clone)]
pub struct LmResult {
    /// Parameters at the optimum.
    pub theta: Vec<f64>,
    /// Whitened residuals there.
    pub residuals: Vec<f64>,
    /// Jacobian of the residuals there (n × p; zero columns for fixed parameters).
    pub jacobian: DMatrix<f64>,
    /// The free mask of the fit.
    pub free: Vec<bool>,
    /// Iterations taken.
    pub iterations: usize,
}

impl LmResult {
    /// Number of free parameters.
    pub fn free_count(&self) -> usize {
        self.free.iter().filter(|&&f| f).count()
    }

    /// (JᵀJ)⁻¹ over the free parameters (zero rows/columns for the fixed), the
    /// covariance for whitened residuals of unit variance; `None` when singular.
    pub fn covariance(&self) -> Option<DMatrix<f64>> {
        self.free_covariance(|_, bread| Some(bread.clone()))
    }

    /// A covariance of the free parameters, `of(J_free, (J_freeᵀJ_free)⁻¹)`, put into
    /// the full parameter matrix (zero rows/columns for the fixed parameters); all
    /// zero when none is free, `None` when JᵀJ is singular or `of` gives none.
    fn free_covariance(
        &self,
        of: impl FnOnce(&DMatrix<f64>, &DMatrix<f64>) -> Option<DMatrix<f64>>,
    ) -> Option<DMatrix<f64>> {
        let idx: Vec<usize> = (0..self.free.len()).filter(|&k| self.free[k]).collect();
        let p = self.free.len();
        let mut out = DMatrix::zeros(p, p);
        if idx.is_empty() {
            return Some(out);
        }
        let js = self.jacobian.select_columns(&idx);
        let bread = (js.transpose() * &js).try_inverse()?;
        let cov = of(&js, &bread)?;
        for (a, &i) in idx.iter().enumerate() {
            for (b, &j) in idx.iter().enumerate() {
                out[(i, j)] = cov[(a, b)];
            }
        }
        Some(out)
    }

    /// Cluster-robust ("sandwich") covariance of the free parameters, the clusters
    /// being the residual index ranges `blocks` (contiguous stretches, each longer than
    /// the residuals' correlation):
    ///
    /// ```text
    /// cov = G/(G−1) · (JᵀJ)⁻¹ · Σ_b (J_bᵀ r_b)(J_bᵀ r_b)ᵀ · (JᵀJ)⁻¹
    /// ```
    ///
    /// with G the number of blocks. It makes no assumption on the residuals inside a
    /// block (correlated noise, or a model error that changes sign along the record):
    /// each block's pull on the parameters counts once, as measured. Zero rows/columns
    /// for fixed parameters; `None` when JᵀJ is singular or there are fewer than two
    /// blocks.
    pub fn cluster_covariance(&self, blocks: &[std::ops::Range<usize>]) -> Option<DMatrix<f64>> {
        self.free_covariance(|js, bread| {
            if blocks.len() < 2 {
                return None;
            }
            let q = js.ncols();
            let mut meat = DMatrix::<f64>::zeros(q, q);
            for b in blocks {
                let mut g = DVector::<f64>::zeros(q);
                for i in b.clone() {
                    for a in 0..q {
                        g[a] += js[(i, a)] * self.residuals[i];
                    }
                }
                meat += &g * g.transpose();
            }
            let g = blocks.len() as f64;
            Some(bread * meat * bread * (g / (g - 1.0)))
        })
    }

    /// Covariance of the free parameters for residuals that are stationary
    /// correlated noise (an autocorrelation-consistent sandwich with one
    /// autocovariance for the whole record):
    ///
    /// ```text
    /// cov = (JᵀJ)⁻¹ · Σ_{|k|≤L} w_k γ_k Σ_t J_t J_{t+k}ᵀ · (JᵀJ)⁻¹,   w_k = 1 − |k|/(L+1)
    /// ```
    ///
    /// γ_k the lag-k autocovariance of the residuals within the contiguous `segments`
    /// (index ranges; no lag crosses a segment boundary), pooled over all of them,
    /// and w_k the Bartlett window (it keeps the covariance positive semi-definite).
    /// Unlike [`LmResult::cluster_covariance`] it does not rest on how the residuals
    /// of a few blocks happen to line up with the Jacobian: where the information sits
    /// in a short stretch (a few blocks), the cluster estimate scatters by a factor of
    /// 2.5 from one noise realisation to the next, this one only with the Jacobian.
    /// It assumes the residual is noise of one spectrum along the record, so it does
    /// not see model error; callers take the larger of it and a robust estimate.
    /// `None` when JᵀJ is singular or there are no residuals.
    pub fn stationary_covariance(&self, segments: &[std::ops::Range<usize>], max_lag: usize) -> Option<DMatrix<f64>> {
        self.free_covariance(|js, bread| {
            let n: usize = segments.iter().map(|s| s.len()).sum();
            if n == 0 {
                return None;
            }
            let q = js.ncols();
            let r = &self.residuals;
            let mut meat = DMatrix::<f64>::zeros(q, q);
            for k in 0..=max_lag {
                let mut gamma = 0.0;
                let mut cross = DMatrix::<f64>::zeros(q, q);
                for s in segments {
                    for t in s.start..s.end.saturating_sub(k) {
                        gamma += r[t] * r[t + k];
                        for a in 0..q {
                            for b in 0..q {
                                cross[(a, b)] += js[(t, a)] * js[(t + k, b)];
                            }
                        }
                    }
                }
                let w = (1.0 - k as f64 / (max_lag + 1) as f64) * gamma / n as f64;
                if k == 0 {
                    meat += cross * w;
                } else {
                    meat += (&cross + cross.transpose()) * w;
                }
            }
            Some(bread * meat * bread)
        })
    }

    /// Variance inflation factor of every free parameter's Jacobian column: 1/(1 − R²)
    /// of its regression on the other free columns (1 = independent, ∞ = a linear
    /// combination of them, or a zero column). 1 for fixed parameters.
    pub fn vif(&self) -> Vec<f64> {
        let idx: Vec<usize> = (0..self.free.len()).filter(|&k| self.free[k]).collect();
        let mut out = vec![1.0; self.free.len()];
        if idx.is_empty() {
            return out;
        }
        let js = self.jacobian.select_columns(&idx);
        let norms: Vec<f64> = (0..idx.len()).map(|k| js.column(k).norm()).collect();
        let mut c = js.transpose() * &js;
        for a in 0..idx.len() {
            for b in 0..idx.len() {
                let d = norms[a] * norms[b];
                c[(a, b)] = if d > 0.0 { c[(a, b)] / d } else { 0.0 };
            }
        }
        match c.clone().try_inverse() {
            Some(inv) => {
                for (a, &k) in idx.iter().enumerate() {
                    out[k] = if norms[a] > 0.0 && inv[(a, a)] > 0.0 { inv[(a, a)] } else { f64::INFINITY };
                }
            }
            None => {
                for &k in &idx {
                    out[k] = f64::INFINITY;
                }
            }
        }
        out
    }
}

/// Bounded Levenberg–Marquardt on whitened residuals `residuals(θ)` (None where the
/// model cannot be evaluated, e.g. a diverging simulation: the step is rejected).
///
/// For models whose every evaluation is a simulation (the dynamic friction fit), where
/// argmin's trust-region [`fit`] would need its model as a function of one abscissa:
/// forward-difference Jacobian (step 10⁻²·scale, taken inward at a bound: a simulated
/// trajectory carries a little ringing whose phase moves with the parameters, and a
/// smaller step would read that jitter as sensitivity), Marquardt's
/// diagonal damping, steps projected onto the box. Stops when the cost falls by less
/// than 10⁻¹⁰ relative or after `max_iter` iterations.
pub fn levenberg_marquardt(
    residuals: &dyn Fn(&[f64]) -> Option<Vec<f64>>,
    theta0: &[f64],
    pr: &LmProblem<'_>,
    max_iter: usize,
) -> Result<LmResult, String> {
    let p = theta0.len();
    let clamp = |k: usize, v: f64| v.clamp(pr.lower[k], pr.upper[k]);
    let mut th: Vec<f64> = (0..p).map(|k| clamp(k, theta0[k])).collect();
    let mut r = residuals(&th).ok_or("the model cannot be evaluated at the start values")?;
    let cost = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
    let mut c = cost(&r);
    let jac = |th: &[f64], r: &[f64]| -> Option<DMatrix<f64>> {
        let mut j = DMatrix::zeros(r.len(), p);
        for k in 0..p {
            if !pr.free[k] {
                continue;
            }
            let mut h = 1e-2 * pr.scale[k];
            if th[k] + h > pr.upper[k] {
                h = -h;
            }
            let mut t2 = th.to_vec();
            t2[k] += h;
            let r2 = residuals(&t2)?;
            for i in 0..r.len() {
                j[(i, k)] = (r2[i] - r[i]) / h;
            }
        }
        Some(j)
    };
    let mut j = jac(&th, &r).ok_or("the model cannot be evaluated next to the start values")?;
    let mut lambda = 1e-3;
    let mut it = 0;
    while it < max_iter {
        it += 1;
        let idx: Vec<usize> = (0..p).filter(|&k| pr.free[k]).collect();
        if idx.is_empty() {
            break;
        }
        let js = j.select_columns(&idx);
        let a = js.transpose() * &js;
        let g = js.transpose() * DVector::from_column_slice(&r);
        let mut improved = false;
        for _ in 0..12 {
            let mut m = a.clone();
            for q in 0..idx.len() {
                let s = pr.scale[idx[q]];
                m[(q, q)] += lambda * a[(q, q)].max(1e-12 / (s * s));
            }
            let Some(step) = m.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let mut cand = th.clone();
            for (q, &k) in idx.iter().enumerate() {
                cand[k] = clamp(k, th[k] + step[q]);
            }
            match residuals(&cand) {
                Some(rc) if cost(&rc) < c => {
                    let rel = (c - cost(&rc)) / c.max(1e-300);
                    th = cand;
                    r = rc;
                    c = cost(&r);
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = rel > 1e-10;
                    break;
                }
                _ => lambda *= 4.0,
            }
        }
        if !improved {
            break;
        }
        j = jac(&th, &r).ok_or("the model cannot be evaluated next to the optimum")?;
    }
    // Final Jacobian at the optimum (possibly after an unimproved last pass).
    Ok(LmResult { theta: th, residuals: r, jacobian: j, free: pr.free.to_vec(), iterations: it })
}

#[cfg(test)]
mod cluster_tests {
    use super::*;

    /// The straight line y = a + b·x by least squares, with the sandwich covariance of
    /// single-point clusters: White's HC0 estimator, whose slope variance has the closed
    /// form Σ(x−x̄)²e² / (Σ(x−x̄)²)², times the G/(G−1) correction.
    #[test]
    fn the_cluster_covariance_of_single_points_is_whites_estimator_of_a_line() {
        let n = 30;
        let x: Vec<f64> = (0..n).map(|i| i as f64 * 0.5).collect();
        // Heteroscedastic, deterministic "noise".
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, &x)| 1.0 + 2.0 * x + (((i * 7) % 5) as f64 - 2.0) * (0.1 + 0.05 * x))
            .collect();
        let res =
            |th: &[f64]| -> Option<Vec<f64>> { Some(x.iter().zip(&y).map(|(x, y)| y - th[0] - th[1] * x).collect()) };
        let pr = LmProblem { lower: &[-1e3, -1e3], upper: &[1e3, 1e3], scale: &[1.0, 1.0], free: &[true, true] };
        let r = levenberg_marquardt(&res, &[0.0, 0.0], &pr, 50).unwrap();
        let xm = x.iter().sum::<f64>() / n as f64;
        let sxx: f64 = x.iter().map(|v| (v - xm).powi(2)).sum();
        let b = x.iter().zip(&y).map(|(x, y)| (x - xm) * y).sum::<f64>() / sxx;
        let a = y.iter().sum::<f64>() / n as f64 - b * xm;
        assert!((r.theta[1] - b).abs() < 1e-6 && (r.theta[0] - a).abs() < 1e-6, "{:?} against {a}, {b}", r.theta);
        let e: Vec<f64> = x.iter().zip(&y).map(|(x, y)| y - a - b * x).collect();
        let hc0 = x.iter().zip(&e).map(|(x, e)| (x - xm).powi(2) * e * e).sum::<f64>() / (sxx * sxx);
        let want = hc0 * n as f64 / (n as f64 - 1.0);
        let blocks: Vec<std::ops::Range<usize>> = (0..n).map(|i| i..i + 1).collect();
        let cov = r.cluster_covariance(&blocks).unwrap();
        assert!((cov[(1, 1)] - want).abs() < 1e-6 * want, "{} against {want}", cov[(1, 1)]);
        // Two halves give a (positive) estimate; one block, whose score is zero at the
        // optimum (the residuals are orthogonal to J), gives none.
        let halves = r.cluster_covariance(&[0..n / 2, n / 2..n]).unwrap();
        assert!(halves[(1, 1)] > 0.0);
        assert!(r.cluster_covariance(std::slice::from_ref(&(0..n))).is_none());
    }

    /// The mean of AR(1) noise x_t = ρ·x_{t−1} + e_t: its variance is the long-run
    /// variance over n, σ²·(1 + ρ)/(1 − ρ)/n with σ² = σ_e²/(1 − ρ²) (the marginal
    /// variance), nine times σ²/n at ρ = 0.8. The stationary covariance of the fitted
    /// level must find it from the residuals alone; lag 0 alone gives σ²/n.
    #[test]
    fn the_stationary_covariance_of_a_mean_of_ar1_noise_is_its_long_run_variance() {
        let (n, rho, sigma_e) = (200_000, 0.8, 0.3);
        let mut y = Vec::with_capacity(n);
        let mut x = 0.0;
        for g in crate::stats::normal_deviates(n, 0x9E37_79B9_7F4A_7C15) {
            x = rho * x + sigma_e * g;
            y.push(5.0 + x);
        }
        let res = |th: &[f64]| -> Option<Vec<f64>> { Some(y.iter().map(|v| v - th[0]).collect()) };
        let pr = LmProblem { lower: &[-1e3], upper: &[1e3], scale: &[1.0], free: &[true] };
        let r = levenberg_marquardt(&res, &[0.0], &pr, 50).unwrap();
        let var = sigma_e * sigma_e / (1.0 - rho * rho);
        let want = var * (1.0 + rho) / (1.0 - rho) / n as f64;
        // The Bartlett window's own shortfall at L lags, 2ρ/((1 − ρ)²(L + 1)) of σ²/n
        // (3 % here), and the estimate's scatter, √(4L/3n) = 3 %: within 10 %.
        let lag = 150;
        let got = r.stationary_covariance(std::slice::from_ref(&(0..n)), lag).unwrap()[(0, 0)];
        let shortfall = 2.0 * rho / ((1.0 - rho).powi(2) * (lag + 1) as f64) * var / n as f64;
        assert!((got / (want - shortfall) - 1.0).abs() < 0.1, "{got:.4e} against the long-run variance {want:.4e}");
        let white = r.stationary_covariance(std::slice::from_ref(&(0..n)), 0).unwrap()[(0, 0)];
        assert!((white / (var / n as f64) - 1.0).abs() < 0.1, "lag 0: {white:.4e} against {:.4e}", var / n as f64);
        // Two segments: no lag crosses the boundary, and the result barely changes.
        let split = r.stationary_covariance(&[0..n / 2, n / 2..n], lag).unwrap()[(0, 0)];
        assert!((split / got - 1.0).abs() < 0.02, "{split:.4e} against {got:.4e}");
    }
}
