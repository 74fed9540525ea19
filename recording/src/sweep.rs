//! The friction map's presliding sweep (a phase-data extension of FORMAT.md,
//! `docs/recording-format.md`): phase `friction-presliding`, data
//! `{"experiment": "friction-presliding", "amplitude": N, "band": [Hz, Hz], "p_AC": Pa,
//! "p_BD": Pa}`. The hydraulic force is `amplitude·w(t)·sin φ(t)`, a logarithmic sine
//! sweep from `band[0]` to `band[1]` over the phase, tapered over [`TAPER`] at each
//! end. One definition for the daemon that drives it and the tools that fit it.

use crate::Phase;
use serde_json::{Map, Value};

/// Phase name and `data.experiment` of the presliding sweep.
pub const PHASE: &str = "friction-presliding";

/// Length of the raised-cosine taper at each end of the sweep [s]: the force starts
/// and ends at zero without a step.
pub const TAPER: f64 = 0.2;

/// A logarithmic sine sweep from `band.0` to `band.1` over `duration` from `t0`,
/// phase zero at `t0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sweep {
    /// Start [s].
    pub t0: f64,
    /// Length [s].
    pub duration: f64,
    /// Lowest and highest frequency [Hz].
    pub band: (f64, f64),
}

impl Sweep {
    /// The sweep of a phase: its start, its length and `data.band`; `None` without a
    /// usable band or end.
    pub fn of(phase: &Phase) -> Option<Sweep> {
        let b = phase.data.get("band")?.as_array()?;
        let (f0, f1) = (b.first()?.as_f64()?, b.get(1)?.as_f64()?);
        let duration = phase.duration()?;
        (f0 > 0.0 && f1 > f0 && duration > 0.0 && b.len() == 2).then_some(Sweep {
            t0: phase.t_start,
            duration,
            band: (f0, f1),
        })
    }

    /// The phase's `data` for a sweep of force `amplitude` [N] with the sources at
    /// `p_ac`, `p_bd` [Pa] (B and D swing around `p_bd`).
    pub fn data(&self, amplitude: f64, p_ac: f64, p_bd: f64) -> Map<String, Value> {
        let mut m = Map::new();
        m.insert("experiment".into(), PHASE.into());
        m.insert("amplitude".into(), amplitude.into());
        m.insert("band".into(), vec![self.band.0, self.band.1].into());
        m.insert("p_AC".into(), p_ac.into());
        m.insert("p_BD".into(), p_bd.into());
        m
    }

    /// Relative rate of the frequency, ln(f1/f0)/duration [1/s].
    fn rate(&self) -> f64 {
        (self.band.1 / self.band.0).ln() / self.duration
    }

    /// The phase φ [rad] at `t`: 2π·f0·(e^(k·(t − t0)) − 1)/k.
    pub fn phase(&self, t: f64) -> f64 {
        let k = self.rate();
        2.0 * std::f64::consts::PI * self.band.0 * (k * (t - self.t0)).exp_m1() / k
    }

    /// The frequency [Hz] at `t`.
    pub fn frequency(&self, t: f64) -> f64 {
        self.band.0 * (self.rate() * (t - self.t0)).exp()
    }

    /// The envelope w at `t` (0 before and after, a raised cosine over [`TAPER`] at
    /// each end, 1 between) and its slope dw/dt [1/s].
    pub fn envelope(&self, t: f64) -> (f64, f64) {
        let u = t - self.t0;
        let edge = u.min(self.duration - u).clamp(0.0, TAPER) / TAPER;
        let w = 0.5 * (1.0 - (std::f64::consts::PI * edge).cos());
        let slope = if edge > 0.0 && edge < 1.0 {
            let s = 0.5 * std::f64::consts::PI / TAPER * (std::f64::consts::PI * edge).sin();
            if u < self.duration - u {
                s
            } else {
                -s
            }
        } else {
            0.0
        };
        (w, slope)
    }

    /// The force [N] at `t` of a sweep of `amplitude`.
    pub fn force(&self, amplitude: f64, t: f64) -> f64 {
        amplitude * self.envelope(t).0 * self.phase(t).sin()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The phase's slope is 2π times the frequency, the envelope's slope the
    /// envelope's difference quotient; the ends are tapered and the data read back.
    #[test]
    fn the_sweep_is_consistent_with_itself_and_reads_back_from_its_data() {
        let s = Sweep { t0: 3.0, duration: 6.0, band: (10.0, 120.0) };
        let h = 1e-6;
        for t in [3.05, 3.1, 4.0, 6.0, 8.9, 8.95] {
            let dphi = (s.phase(t + h) - s.phase(t - h)) / (2.0 * h);
            let w = 2.0 * std::f64::consts::PI * s.frequency(t);
            assert!((dphi / w - 1.0).abs() < 1e-6, "t = {t}: {dphi} against {w}");
            let dw = (s.envelope(t + h).0 - s.envelope(t - h).0) / (2.0 * h);
            assert!((dw - s.envelope(t).1).abs() < 1e-4, "t = {t}: {dw} against {:?}", s.envelope(t));
        }
        assert_eq!((s.frequency(3.0), s.phase(3.0)), (10.0, 0.0));
        assert!((s.frequency(9.0) - 120.0).abs() < 1e-9);
        assert_eq!([s.force(100.0, 3.0), s.force(100.0, 9.0), s.envelope(5.0).0], [0.0, 0.0, 1.0]);
        let phase = Phase { name: PHASE.into(), t_start: 3.0, t_end: Some(9.0), data: s.data(150.0, 5.4e5, 5e5) };
        assert_eq!(phase.experiment(), Some(PHASE));
        assert_eq!(Sweep::of(&phase), Some(s));
        let mut bad = phase.clone();
        bad.data.insert("band".into(), vec![40.0, 10.0].into());
        assert_eq!(Sweep::of(&bad), None, "a falling band is not a sweep");
    }
}
