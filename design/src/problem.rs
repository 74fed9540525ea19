//! The sizing problem of MODEL.md §9 as a function of the free variables, and its
//! objective e_t = Σ_i |v_r,i − v_d,i| between the sorted velocity set and the
//! desired distribution.
//!
//! The velocity set comes from the model's one implementation
//! ([`model::velocity_set::fill_sorted_entries`]) into a buffer the caller keeps, so
//! an evaluation allocates nothing. The search works in the unit cube: free variable
//! j is `lo_j + u_j·(hi_j − lo_j)`; outside the cube the point is clamped onto it and
//! a penalty proportional to the distance is added, so the derivative-free solvers
//! never leave the bounds in the result. The displacements are sorted after mapping:
//! the velocity set does not depend on which pump is called P1, so D_1 ≤ D_2 ≤ D_3
//! holds without cutting the search space.

use crate::requirements::{Requirements, VELOCITIES};
use model::velocity_set::{fill_sorted_entries, VelocityEntry};

/// Number of pumps of the designed digital pump.
pub const PUMPS: usize = 3;

/// One actuator: what a rig file needs to reproduce its velocity set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuator {
    /// Chamber areas A_A, A_B, A_C, A_D [m²].
    pub areas: [f64; 4],
    /// Pump displacements D_1 ≤ D_2 ≤ D_3 [m³/rev].
    pub displacements: [f64; PUMPS],
    /// Shaft speed n [rev/s].
    pub speed: f64,
}

impl Actuator {
    /// Nominal pump flows D_i·n [m³/s] (the product the rig's `pump_flow` computes).
    pub fn flows(&self) -> [f64; PUMPS] {
        self.displacements.map(|d| d * self.speed)
    }

    /// The sorted velocity set (allocates; for reports).
    pub fn velocity_set(&self) -> Vec<VelocityEntry> {
        let mut out = Vec::with_capacity(VELOCITIES);
        fill_sorted_entries(&self.areas, &self.flows(), &mut out);
        out
    }

    /// The design rounded to what is machined and written to a rig file: areas to
    /// 0.001 cm², displacements to 0.001 cm³/rev. The rounded value is the f64 the
    /// rig-file parser reads back from the written text, so the velocity table of the
    /// report and of `daq rig velocities` on the written rig are the same numbers.
    pub fn rounded(&self) -> Actuator {
        Actuator {
            areas: self.areas.map(|a| round_text(a, 1e4, "e-4")),
            displacements: self.displacements.map(|d| round_text(d, 1e6, "e-6")),
            speed: self.speed,
        }
    }
}

/// `x` in display units (`x·scale`) rounded to three decimals, back to SI through the
/// decimal text, exactly as `"12.863 cm^2"` is parsed.
fn round_text(x: f64, scale: f64, exp: &str) -> f64 {
    format!("{:.3}{exp}", x * scale).parse().unwrap_or(x)
}

/// What is being sized.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Geometry {
    /// Cylinder and pumps (`design size`): A_B, A_C, A_A − A_D fixed by the
    /// requirements, A_D free in its feasible range.
    Sized {
        /// A_B = A_e [m²].
        a_b: f64,
        /// A_C = A_B/α [m²].
        a_c: f64,
        /// A_A − A_D = A_C·(α² − 1)/(α + 1) [m²].
        k: f64,
        /// Feasible range of A_D [m²].
        a_d: (f64, f64),
    },
    /// Pumps only, for an existing cylinder (`design pumps`).
    Fixed([f64; 4]),
}

/// A sizing problem: geometry, speed, displacement bounds and target.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// What is free.
    pub geometry: Geometry,
    /// Shaft speed [rev/s].
    pub speed: f64,
    /// Displacement bounds [m³/rev].
    pub displacement: (f64, f64),
    /// Desired velocities, sorted, one per entry of the set [m/s].
    pub desired: Vec<f64>,
    /// Penalty per unit of distance outside the unit cube [m/s].
    penalty: f64,
}

impl Problem {
    /// The full sizing problem of a requirements file with a desired distribution.
    pub fn sizing(req: &Requirements, desired: Vec<f64>) -> Problem {
        let (a_b, a_c, k, a_d) = req.sized_geometry().expect("requirements were checked on reading");
        Problem::new(Geometry::Sized { a_b, a_c, k, a_d }, req.speed, req.bounds.displacement, desired)
    }

    /// A problem from its parts.
    pub fn new(geometry: Geometry, speed: f64, displacement: (f64, f64), desired: Vec<f64>) -> Problem {
        let span = desired.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        Problem { geometry, speed, displacement, penalty: 10.0 * span * desired.len() as f64, desired }
    }

    /// Number of free variables (4 when sizing, 3 for pumps only).
    pub fn dim(&self) -> usize {
        match self.geometry {
            Geometry::Sized { .. } => 1 + PUMPS,
            Geometry::Fixed(_) => PUMPS,
        }
    }

    /// The actuator at a point of the unit cube (clamped onto it).
    pub fn actuator(&self, u: &[f64]) -> Actuator {
        let lerp = |(lo, hi): (f64, f64), t: f64| lo + t.clamp(0.0, 1.0) * (hi - lo);
        let (areas, du) = match self.geometry {
            Geometry::Sized { a_b, a_c, k, a_d } => {
                let a_d = lerp(a_d, u[0]);
                ([a_d + k, a_b, a_c, a_d], &u[1..])
            }
            Geometry::Fixed(a) => (a, u),
        };
        let mut d = [0.0; PUMPS];
        for (d, &t) in d.iter_mut().zip(du) {
            *d = lerp(self.displacement, t);
        }
        d.sort_by(f64::total_cmp);
        Actuator { areas, displacements: d, speed: self.speed }
    }

    /// The point of the unit cube of an actuator's free variables (A_D and the
    /// displacements), e.g. the source's starting point.
    pub fn point(&self, a_d: f64, displacements: [f64; PUMPS]) -> Vec<f64> {
        let inv = |(lo, hi): (f64, f64), x: f64| ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
        let mut u = Vec::with_capacity(self.dim());
        if let Geometry::Sized { a_d: r, .. } = self.geometry {
            u.push(inv(r, a_d));
        }
        u.extend(displacements.iter().map(|&d| inv(self.displacement, d)));
        u
    }

    /// e_t = Σ_i |v_r,i − v_d,i| of an actuator [m/s]; `buf` is reused (no allocation
    /// once it holds one set).
    pub fn total_error(&self, act: &Actuator, buf: &mut Vec<VelocityEntry>) -> f64 {
        fill_sorted_entries(&act.areas, &act.flows(), buf);
        buf.iter().zip(&self.desired).map(|(e, d)| (e.velocity - d).abs()).sum()
    }

    /// The objective the search minimises at a point of (or near) the unit cube:
    /// e_t of the clamped point plus the penalty for leaving the cube.
    pub fn cost(&self, u: &[f64], buf: &mut Vec<VelocityEntry>) -> f64 {
        let outside: f64 = u.iter().map(|&t| (-t).max(t - 1.0).max(0.0)).sum();
        self.total_error(&self.actuator(u), buf) + self.penalty * outside
    }

    /// Every constraint of MODEL.md §9 at an actuator: bounds on every area and
    /// displacement, the four mode constraints, D_1 ≤ D_2 ≤ D_3, and (when sizing) the
    /// relations A_B = A_e, A_C = A_B/α, A_A = A_D + A_C·(α² − 1)/(α + 1), within
    /// `tol` [m²] for the rounded design. Returns the violated ones, by name.
    pub fn violations(&self, act: &Actuator, area_bounds: (f64, f64), tol: f64) -> Vec<String> {
        let [a_a, a_b, a_c, a_d] = act.areas;
        let mut v = Vec::new();
        let mut need = |ok: bool, what: &str| {
            if !ok {
                v.push(what.to_string());
            }
        };
        if let Geometry::Sized { a_b: ab, a_c: ac, k, .. } = self.geometry {
            for (n, a) in ["A_A", "A_B", "A_C", "A_D"].iter().zip(act.areas) {
                need(a >= area_bounds.0 - tol && a <= area_bounds.1 + tol, &format!("{n} within the area bounds"));
            }
            need((a_b - ab).abs() <= tol, "A_B = A_e");
            need((a_c - ac).abs() <= tol, "A_C = A_B/alpha");
            need((a_a - a_d - k).abs() <= 2.0 * tol, "A_A = A_D + A_C·(alpha² − 1)/(alpha + 1)");
        }
        need(a_a + a_c >= a_d, "A_A + A_C ≥ A_D");
        need(a_a + a_c >= a_b, "A_A + A_C ≥ A_B");
        need(a_b + a_d >= a_a, "A_B + A_D ≥ A_A");
        need(a_b + a_d >= a_c, "A_B + A_D ≥ A_C");
        let dt = 0.5e-9;
        for (i, d) in act.displacements.iter().enumerate() {
            need(
                *d >= self.displacement.0 - dt && *d <= self.displacement.1 + dt,
                &format!("D_{} within the displacement bounds", i + 1),
            );
        }
        need(act.displacements.windows(2).all(|w| w[0] <= w[1]), "D_1 ≤ D_2 ≤ D_3");
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::target::TargetSpec;
    use std::path::Path;

    fn case() -> (Requirements, Problem) {
        let r = Requirements::parse(include_str!("../examples/case-study.toml"), Path::new("c.toml")).unwrap();
        let desired = TargetSpec::Linear.desired(-r.v_max(), r.v_max()).unwrap();
        let p = Problem::sizing(&r, desired);
        (r, p)
    }

    #[test]
    fn mapping_keeps_the_relations_and_sorts_the_pumps() {
        let (r, p) = case();
        let act = p.actuator(&[0.3, 0.9, 0.1, 0.5]);
        let [a_a, a_b, a_c, a_d] = act.areas;
        assert_eq!(a_b, r.equivalent_area());
        assert!((a_c - a_b / 1.2).abs() < 1e-18);
        assert!((a_a - a_d - a_c * (1.44 - 1.0) / 2.2).abs() < 1e-15);
        assert!(act.displacements.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(p.violations(&act, r.bounds.area, 1e-12), Vec::<String>::new());
        // Outside the cube: clamped, and costlier than the clamped point.
        let mut buf = Vec::new();
        assert!(p.cost(&[-0.5, 0.9, 0.1, 0.5], &mut buf) > p.cost(&[0.0, 0.9, 0.1, 0.5], &mut buf));
        assert_eq!(p.actuator(&[-0.5, 0.9, 0.1, 0.5]), p.actuator(&[0.0, 0.9, 0.1, 0.5]));
    }

    #[test]
    fn objective_is_the_sum_of_entry_errors_of_the_models_velocity_set() {
        let (_, p) = case();
        let act = p.actuator(&[0.2, 0.1, 0.2, 0.3]);
        let mut buf = Vec::new();
        let e_t = p.total_error(&act, &mut buf);
        let set = act.velocity_set();
        assert_eq!(set.len(), 43);
        let direct: f64 = set.iter().zip(&p.desired).map(|(e, d)| (e.velocity - d).abs()).sum();
        assert_eq!(e_t, direct);
        let cap = buf.capacity();
        for _ in 0..100 {
            p.total_error(&act, &mut buf);
        }
        assert_eq!(buf.capacity(), cap, "no reallocation across evaluations");
    }

    #[test]
    fn rounding_goes_through_the_decimal_text() {
        let a = Actuator { areas: [1.2345678e-3, 1e-3, 8e-4, 5e-4], displacements: [1.23456e-6; 3], speed: 20.0 };
        let r = a.rounded();
        assert_eq!(r.areas[0], "12.346e-4".parse::<f64>().unwrap());
        assert_eq!(r.displacements[0], "1.235e-6".parse::<f64>().unwrap());
        assert_eq!(config::units::parse_as("12.346 cm^2", config::units::Kind::Area).unwrap(), r.areas[0]);
    }
}
