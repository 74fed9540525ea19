//! Laminar leak: `q = C·(p_a − p_b)` (internal leakage between chambers, pump
//! leakage in laminar form).

use super::Flow;

/// Laminar flow with coefficient `c` [m³/(s·Pa)].
#[inline]
pub fn flow(c: f64, pa: f64, pb: f64) -> Flow {
    Flow { q: c * (pa - pb), dq_dpa: c, dq_dpb: -c }
}
