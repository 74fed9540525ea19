//! Energy accounting (MODEL.md §5):
//! `E_in = ∫ Σ_i q_out,i·Δp_i dt` (hydraulic power delivered by the pumps),
//! `E_out = ∫ F_h·v dt` (mechanical power on the rod), `E_diss = E_in − E_out`,
//! `η = E_out / E_in`.

/// Energy figures of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Energy {
    /// Hydraulic input energy [J].
    pub e_in: f64,
    /// Mechanical output energy [J].
    pub e_out: f64,
}

impl Energy {
    /// Dissipated energy [J].
    pub fn e_diss(&self) -> f64 {
        self.e_in - self.e_out
    }
    /// Efficiency η (0 when nothing went in).
    pub fn efficiency(&self) -> f64 {
        if self.e_in > 0.0 {
            self.e_out / self.e_in
        } else {
            0.0
        }
    }
}
