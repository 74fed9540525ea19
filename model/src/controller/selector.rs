//! Valve selector: among the velocity set choose the entry minimising the switching
//! cost `c_s = |v_i − U1|` (ties: lower working pressure, i.e. smaller regenerating
//! area — the set's sort order already puts those first). The selection may change
//! only if at least dT_min has passed since the last change.

use crate::velocity_set::VelocitySet;

/// Nearest-velocity selector with a minimum dwell time.
#[derive(Debug, Clone, PartialEq)]
pub struct Selector {
    /// The velocity set (static; [`Selector::set_table`] replaces it for dT_v updates).
    pub set: VelocitySet,
    /// Minimum time between selection changes [s].
    pub dt_min: f64,
    current: usize,
    last_change: f64,
}

impl Selector {
    /// Selector starting at the stop entry.
    pub fn new(set: VelocitySet, dt_min: f64) -> Selector {
        let current = set.stop_index();
        Selector { set, dt_min, current, last_change: f64::NEG_INFINITY }
    }

    /// Entry with the lowest switching cost for U1 (first of equals).
    pub fn nearest(&self, u1: f64) -> usize {
        let mut best = 0;
        let mut best_cost = f64::INFINITY;
        for (i, e) in self.set.entries.iter().enumerate() {
            let c = (e.velocity - u1).abs();
            if c < best_cost - 1e-15 {
                best = i;
                best_cost = c;
            }
        }
        best
    }

    /// Selection at time t for request U1.
    pub fn select(&mut self, t: f64, u1: f64) -> usize {
        let best = self.nearest(u1);
        if best != self.current && t - self.last_change >= self.dt_min - 1e-9 {
            self.current = best;
            self.last_change = t;
        }
        self.current
    }

    /// Currently selected entry.
    pub fn current(&self) -> usize {
        self.current
    }

    /// Time of the last selection change.
    pub fn last_change(&self) -> f64 {
        self.last_change
    }

    /// Replace the velocity table (same order of entries is not required; the current
    /// selection is kept by chamber mode and pumps).
    pub fn set_table(&mut self, set: VelocitySet) {
        let cur = &self.set.entries[self.current];
        let (m, p) = (cur.chamber_mode, cur.pumps);
        self.current = set.entries.iter().position(|e| e.chamber_mode == m && e.pumps == p).unwrap_or(set.stop_index());
        self.set = set;
    }
}
