//! PID stage: `U1 = K_v·(K_p·e + K_i·∫e dt + K_d·de/dt)` [m/s], with K_v converting
//! position error into velocity (2.75 1/s on the reference rig).

use crate::rig::ControllerParams;

/// Discrete PID (rectangular integral, backward-difference derivative).
#[derive(Debug, Clone, PartialEq)]
pub struct Pid {
    k_p: f64,
    k_i: f64,
    k_d: f64,
    k_v: f64,
    dt: f64,
    integral: f64,
    last_e: Option<f64>,
}

impl Pid {
    /// From controller settings.
    pub fn new(p: &ControllerParams) -> Pid {
        Pid { k_p: p.k_p, k_i: p.k_i, k_d: p.k_d, k_v: p.k_v, dt: p.period, integral: 0.0, last_e: None }
    }

    /// One sample with error e [m]; returns U1 [m/s].
    pub fn step(&mut self, e: f64) -> f64 {
        self.integral += e * self.dt;
        let de = self.last_e.map_or(0.0, |l| (e - l) / self.dt);
        self.last_e = Some(e);
        self.k_v * (self.k_p * e + self.k_i * self.integral + self.k_d * de)
    }
}
