//! Relief valve: `q = k_r·max(p_a − p_b − p_set, 0)` from the protected node a to
//! tank b (MODEL.md §2; the setting is relative to the downstream pressure).

use super::Flow;
use crate::rig::ReliefParams;

/// Relief flow a → b.
#[inline]
pub fn flow(r: &ReliefParams, pa: f64, pb: f64) -> Flow {
    let over = pa - pb - r.p_set;
    if over > 0.0 {
        Flow { q: r.k * over, dq_dpa: r.k, dq_dpb: -r.k }
    } else {
        Flow::default()
    }
}
