//! What each tick costs, stage by stage, so a late tick can be blamed: on the machine
//! (the loop woke up late, its work was normal) or on one of the daemon's stages.
//!
//! Per tick the loop measures nine durations ([`Series`]): how late it woke after its
//! deadline, its whole work from wake-up to the recording hand-off, and each of the
//! seven stages of [`recording::STAGES`]. [`CostMeter`] keeps them without allocating:
//! one second's worth in fixed buffers (exact p50/p99/max for `/bench/health`), and
//! the whole run in log-linear histograms (p50/p99/max within 1/64 for the run
//! summary, however long the run).

use recording::{Spread, TickCost, STAGES};
use std::time::Duration;

/// The measured series: wake-up lateness, work, then the stages in [`STAGES`] order
/// (the spreads of a [`TickCost`], in its order).
pub const SERIES: usize = TickCost::SPREADS;

/// Index of each series in a tick's sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Series {
    /// Wake-up after the deadline (0 at `--speed max`).
    WakeLate = 0,
    /// Wake-up to the end of the record stage.
    Work = 1,
    /// `Backend::read_scan`.
    Read = 2,
    /// Raw → SI.
    Calibrate = 3,
    /// Trip checks on the scan, requests, recording and overruns.
    Safety = 4,
    /// The experiment program, its controller excluded.
    Program = 5,
    /// The position/velocity controller.
    Controller = 6,
    /// Interlock, `Backend::write_command` and the boards' reports.
    Actuate = 7,
    /// Hand-off of the tick's messages to the recording queue.
    Record = 8,
}

/// Sub-buckets per power of two in the run histograms (relative resolution 1/64).
const SUB: u32 = 64;
/// Powers of two covered above the linear range: up to 2^(6+26) ns ≈ 4.3 s.
const OCTAVES: u32 = 27;
const BUCKETS: usize = (SUB * OCTAVES) as usize;

/// Histogram bucket of a duration in ns: exact below 64 ns, then 64 buckets per octave.
fn bucket(ns: u32) -> usize {
    if ns < SUB {
        return ns as usize;
    }
    let octave = 31 - ns.leading_zeros() - (SUB.trailing_zeros()); // ≥ 0
    let sub = (ns >> octave) - SUB; // 0 … 63
    (((octave + 1) * SUB + sub) as usize).min(BUCKETS - 1)
}

/// Lower edge of a bucket [ns].
fn bucket_floor(b: usize) -> u64 {
    let b = b as u32;
    if b < SUB {
        return u64::from(b);
    }
    let octave = b / SUB - 1;
    u64::from(SUB + b % SUB) << octave
}

/// One run's distribution of one series.
#[derive(Debug, Clone)]
struct Histogram {
    counts: Vec<u32>,
    n: u64,
    max_ns: u32,
}

impl Histogram {
    fn new() -> Histogram {
        Histogram { counts: vec![0; BUCKETS], n: 0, max_ns: 0 }
    }

    fn add(&mut self, ns: u32) {
        let b = bucket(ns);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.n += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// The `q` quantile [µs] (lower edge of its bucket, so within 1/64 below the truth).
    fn quantile_us(&self, q: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let rank = ((self.n - 1) as f64 * q).round() as u64;
        let mut seen = 0u64;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen > rank {
                return bucket_floor(b) as f64 * 1e-3;
            }
        }
        f64::from(self.max_ns) * 1e-3
    }

    fn spread(&self) -> Spread {
        Spread { p50_us: self.quantile_us(0.5), p99_us: self.quantile_us(0.99), max_us: f64::from(self.max_ns) * 1e-3 }
    }
}

/// p50/p99/max [µs] of one second's samples [ns] (reordered in place).
fn exact_spread(v: &mut [u32]) -> Spread {
    let [p50, p99, max] = order_statistics(v).map(|ns| f64::from(ns) * 1e-3);
    Spread { p50_us: p50, p99_us: p99, max_us: max }
}

/// Median, 99th percentile (rank rounded to the nearest sample) and maximum of `v`,
/// in its own unit; zeros when empty. Reorders `v`, allocates nothing.
pub fn order_statistics(v: &mut [u32]) -> [u32; 3] {
    if v.is_empty() {
        return [0; 3];
    }
    let mut at = |q: f64| {
        let k = ((v.len() - 1) as f64 * q).round() as usize;
        *v.select_nth_unstable(k).1
    };
    let (p50, p99) = (at(0.5), at(0.99));
    [p50, p99, v.iter().copied().max().unwrap_or(0)]
}

/// A duration in ns, saturated to what a sample holds (4.3 s).
pub fn nanos(d: Duration) -> u32 {
    d.as_nanos().min(u128::from(u32::MAX)) as u32
}

/// Collects the ticks' costs (see the module docs). All buffers are sized by
/// [`CostMeter::new`]; recording a tick and closing a second do not allocate.
#[derive(Debug, Clone)]
pub struct CostMeter {
    second: [Vec<u32>; SERIES],
    run: [Histogram; SERIES],
}

impl CostMeter {
    /// A meter for seconds of `ticks_per_s` ticks.
    pub fn new(ticks_per_s: usize) -> CostMeter {
        CostMeter {
            second: std::array::from_fn(|_| Vec::with_capacity(ticks_per_s.max(1))),
            run: std::array::from_fn(|_| Histogram::new()),
        }
    }

    /// One tick's durations [ns], indexed by [`Series`]. A tick beyond the second's
    /// capacity still counts for the run.
    pub fn record(&mut self, sample: &[u32; SERIES]) {
        for ((s, r), &ns) in self.second.iter_mut().zip(&mut self.run).zip(sample) {
            if s.len() < s.capacity() {
                s.push(ns);
            }
            r.add(ns);
        }
    }

    /// The cost of the second since the last call (exact percentiles), and starts the
    /// next second.
    pub fn close_second(&mut self) -> TickCost {
        let mut spreads = [Spread::default(); SERIES];
        for (out, s) in spreads.iter_mut().zip(&mut self.second) {
            *out = exact_spread(s);
            s.clear();
        }
        TickCost::from_spreads(&spreads)
    }

    /// The whole run's cost so far (percentiles within 1/64 below the truth).
    pub fn run(&self) -> TickCost {
        TickCost::from_spreads(&std::array::from_fn(|i| self.run[i].spread()))
    }
}

/// `{"p50_us":…, "p99_us":…, "max_us":…}`.
fn spread_json(s: &Spread) -> serde_json::Value {
    serde_json::json!({"p50_us": s.p50_us, "p99_us": s.p99_us, "max_us": s.max_us})
}

/// The cost as JSON (`daq status`, the serve daemon's last run): `wake_late`, `work`
/// and `stages` by name, each with p50/p99/max in µs.
pub fn to_json(c: &TickCost) -> serde_json::Value {
    let stages: serde_json::Map<String, serde_json::Value> =
        STAGES.iter().zip(&c.stages).map(|(n, s)| (n.to_string(), spread_json(s))).collect();
    serde_json::json!({"wake_late": spread_json(&c.wake_late), "work": spread_json(&c.work), "stages": stages})
}

/// One line for the run summary: the tick's work, the wake-up lateness, and each
/// stage's p99 (`tick work p50/p99/max 38/91/310 µs (p99: read 20, …); woke late p99 12 µs`).
pub fn summary_line(c: &TickCost) -> String {
    let by_stage: Vec<String> = STAGES.iter().zip(&c.stages).map(|(n, s)| format!("{n} {}", us(s.p99_us))).collect();
    format!(
        "tick work p50/p99/max {}/{}/{} µs (p99: {} µs); woke late p99 {} µs, max {} µs",
        us(c.work.p50_us),
        us(c.work.p99_us),
        us(c.work.max_us),
        by_stage.join(", "),
        us(c.wake_late.p99_us),
        us(c.wake_late.max_us)
    )
}

/// Microseconds for the summary: one decimal below 10 µs (most stages take well
/// under a microsecond, which whole numbers would show as 0), whole above.
fn us(v: f64) -> String {
    if v.abs() < 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_and_summary_name_every_stage() {
        let mut c = TickCost::default();
        c.stages[6].p99_us = 12.5;
        c.work.p99_us = 91.0;
        let j = to_json(&c);
        assert_eq!(j["stages"]["record"]["p99_us"], 12.5);
        assert_eq!(j["stages"].as_object().unwrap().len(), 7);
        let line = summary_line(&c);
        assert!(line.contains("tick work p50/p99/max 0.0/91/0.0 µs") && line.contains("record 12"), "{line}");
        assert!(line.contains("read 0.0"), "a stage under 10 µs keeps a decimal: {line}");
    }

    #[test]
    fn buckets_are_monotonic_and_within_a_64th() {
        let mut last = 0;
        for ns in (0..100_000u32).chain([1 << 20, u32::MAX / 3, u32::MAX]) {
            let b = bucket(ns);
            assert!(b >= last, "{ns}");
            last = b;
            let floor = bucket_floor(b);
            assert!(floor <= u64::from(ns), "{ns}: floor {floor}");
            if b < BUCKETS - 1 {
                assert!((u64::from(ns) - floor) as f64 <= floor as f64 / 64.0 + 1.0, "{ns}: floor {floor}");
            }
        }
        assert_eq!(bucket(63), 63);
        assert_eq!(bucket_floor(bucket(64)), 64);
        assert_eq!(bucket_floor(bucket(1007)), 1000);
    }

    #[test]
    fn a_second_reports_exact_percentiles_and_the_run_close_ones() {
        let mut m = CostMeter::new(1000);
        // Read takes k µs in tick k (1..=1000): p50 = 501, p99 = 990, max = 1000 (rank rounding).
        for k in 1..=1000u32 {
            let mut s = [0u32; SERIES];
            s[Series::Read as usize] = k * 1000;
            s[Series::Work as usize] = 5000;
            m.record(&s);
        }
        let c = m.close_second();
        let read = c.stages[0];
        assert_eq!((read.p50_us, read.p99_us, read.max_us), (501.0, 990.0, 1000.0));
        assert_eq!(c.work, Spread { p50_us: 5.0, p99_us: 5.0, max_us: 5.0 });
        assert_eq!(c.wake_late, Spread::default());
        let r = m.run().stages[0];
        assert!(r.p50_us <= 501.0 && r.p50_us >= 501.0 * (1.0 - 1.0 / 64.0), "{r:?}");
        assert!(r.p99_us <= 990.0 && r.p99_us >= 990.0 * (1.0 - 1.0 / 64.0), "{r:?}");
        assert_eq!(r.max_us, 1000.0);
        // The next second starts empty.
        let mut s = [0u32; SERIES];
        s[Series::Read as usize] = 7000;
        m.record(&s);
        assert_eq!(m.close_second().stages[0].max_us, 7.0);
        assert_eq!(m.run().stages[0].max_us, 1000.0, "the run keeps its maximum");
    }
}
