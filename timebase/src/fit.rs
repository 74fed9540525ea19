//! [`ClockFit`]: the lower-envelope estimator.

/// Maps a remote clock onto the local time base from one-way observations
/// `remote = a + b · local + d`, `d ≥ 0`, by fitting a line to the lower envelope of
/// the observations.
///
/// # Method
///
/// Local time is cut into windows of `window` seconds, each window contributes its
/// minimum-delay observation, and each time a window closes the line is refitted to
/// those of the last [`ClockFit::WINDOWS`] windows:
///
/// 1. **The minimum of a window is taken under the fitted skew.** The observation with
///    the least delay is the one with the smallest `remote − b · local`, which is the
///    smallest `remote − local` only if `b = 1`: at 500 ppm a 0.5 s window tilts by
///    250 µs, several times the jitter of its best observations, and ranking by
///    `remote − local` favours one end of the window over a better observation
///    elsewhere in it. So a window keeps the lower convex hull of its observations in
///    `(local, remote − local)` (the observations that are the minimum for *some*
///    skew: a handful, at most [`ClockFit::HULL`]), and each refit takes from every
///    window the vertex lowest under the skew being fitted, refitting until that
///    choice settles. The fit is then the same whatever the drift.
/// 2. **Skew: least squares over the window minima.** Each minimum sits above the true
///    envelope by the smallest delay excess of its window, small and one-sided; least
///    squares averages that over the windows, so the slope does not hang on any two of
///    them (a fit through the envelope alone, the lower hull edge of all minima, did
///    no better in simulation: its slope rests on two windows, and early on one of
///    them is often the last one, whatever its height).
/// 3. **Trimming.** A window in which *every* observation was late (a burst of bus
///    load, a scheduling stall, sparse observations that all fell in the tail) has a
///    minimum far above the envelope, and least squares would follow it: one window
///    5 ms high at the end of a 16 s span tilts the slope by some 57 ppm. So the
///    minima are measured against the lowest of them along the fitted line, and those
///    more than [`ClockFit::TRIM_FACTOR`] times the median of these heights (and more
///    than [`ClockFit::TRIM_FLOOR`]) above it are left out of the next fit. The (upper)
///    median keeps more than half of the windows and at least two; with noise that is
///    one-sided, leaving out the upper tail also moves the fit towards the envelope.
/// 4. **Offset: through the lower envelope, not the least-squares intercept.** The
///    least-squares line runs through the *mean* of the minima, which sits above the
///    envelope by the mean delay excess of a window minimum, and that depends on the
///    jitter and on how many observations a window holds (with 300 µs of exponential
///    jitter, about 6 µs at 50 observations a window but 60 µs at 5). So the line is
///    shifted down until it touches the lowest of the last
///    [`ClockFit::ENVELOPE_WINDOWS`] kept windows, none of whose observations then lies
///    below it. With `d ≥ 0` no observation lies below the true envelope, so the lowest
///    of several windows is the closest to it, and late observations cannot move it at
///    all. The shift is taken over the *latest* windows rather than the whole ring
///    because the line is used at the newest end: pinned to a minimum up to 16 s back,
///    the slope's error acts over 16 s (in simulation at 100 Hz the worst error after
///    20 s was twice that of pinning to the last 4 s, at 10 Hz 1.7 times), while the
///    best of 8 windows is hardly higher than the best of 32.
///
/// Until two windows are complete the skew is 1 and the offset is the smallest
/// `remote − local` seen so far. The first fits rest on a few windows, and with them
/// on luck: a window without any observation near the minimum delay (at 50
/// observations of 300 µs exponential jitter, one in 65 has none within 25 µs) cannot
/// be told from a tilt until more windows disagree with it. Accuracy therefore
/// improves over the first ring's span (16 s), see the tests for figures.
///
/// The minimum delay itself cannot be told from the offset by one-way observations, so
/// it is taken as zero: [`ClockFit::to_local`] places a remote stamp where an event seen
/// with the minimum delay would have been. Both mappings extrapolate the line fitted
/// when the last window closed. A skew that changes within the ring's span bends the
/// envelope, which a line follows with an error of about `(db/dt) · span² / 12`
/// (2 µs at 0.1 ppm/s over 16 s).
///
/// # Cost
///
/// All state is in fixed arrays (about 9 KiB): nothing allocates, in [`ClockFit::new`]
/// or after. [`ClockFit::observe`] is O([`ClockFit::HULL`]), except when it closes a
/// window (every `window` seconds of local time) and refits, which is
/// O(`WINDOWS` · `HULL`) per pass, a few passes; the mappings are O(1).
///
/// Local time is expected to run forward; an observation a little earlier than the
/// open window (reordered) is counted in the open window. The daemon should take its
/// local stamp *before* the event it stamps (before sending the command), so that
/// anything between the two adds to the delay rather than taking from it. After a
/// step of the remote clock (a board reset), start over with a new `ClockFit`.
#[derive(Clone, Debug)]
pub struct ClockFit {
    window: f64,
    observations: u64,
    /// Local time of the first observation: the origin of the window grid.
    origin: f64,
    /// Start of the open window.
    open_start: f64,
    /// The open window's observations.
    open: Hull,
    /// Smallest `remote − local` so far, the offset before the first fit.
    least: f64,
    /// The last closed windows, oldest first from `head`.
    ring: [Hull; ClockFit::WINDOWS],
    head: usize,
    len: usize,
    /// The line fitted when the last window closed, once two are complete.
    fit: Option<Line>,
}

/// `remote − local = alpha + beta · (local − centre)`.
#[derive(Clone, Copy, Debug)]
struct Line {
    centre: f64,
    alpha: f64,
    beta: f64,
}

impl Line {
    /// `remote − local` at `local`.
    fn excess(&self, local: f64) -> f64 {
        self.alpha + self.beta * (local - self.centre)
    }
}

/// The lower convex hull of a window's observations `(local, remote − local)`, by
/// increasing `local`. One slot more than [`ClockFit::HULL`] so that an insertion can
/// be made before the hull is pruned back.
#[derive(Clone, Copy, Debug)]
struct Hull {
    len: usize,
    vertices: [(f64, f64); ClockFit::HULL + 1],
}

/// Whether `q` lies strictly below the chord from `a` to `c` (`a.0 < q.0 < c.0`).
fn below(a: (f64, f64), q: (f64, f64), c: (f64, f64)) -> bool {
    (q.1 - a.1) * (c.0 - a.0) < (c.1 - a.1) * (q.0 - a.0)
}

impl Hull {
    const EMPTY: Hull = Hull { len: 0, vertices: [(0.0, 0.0); ClockFit::HULL + 1] };

    fn vertices(&self) -> &[(f64, f64)] {
        &self.vertices[..self.len]
    }

    fn remove(&mut self, i: usize) {
        self.vertices.copy_within(i + 1..self.len, i);
        self.len -= 1;
    }

    /// Adds an observation, keeping only the lower convex hull.
    fn insert(&mut self, p: (f64, f64)) {
        let mut i = self.vertices().partition_point(|v| v.0 <= p.0);
        if i > 0 && self.vertices[i - 1].0 == p.0 {
            if p.1 >= self.vertices[i - 1].1 {
                return;
            }
            i -= 1;
            self.remove(i);
        }
        if i > 0 && i < self.len && !below(self.vertices[i - 1], p, self.vertices[i]) {
            return;
        }
        self.vertices.copy_within(i..self.len, i + 1);
        self.vertices[i] = p;
        self.len += 1;
        while i >= 2 && !below(self.vertices[i - 2], self.vertices[i - 1], p) {
            self.remove(i - 1);
            i -= 1;
        }
        while i + 2 < self.len && !below(p, self.vertices[i + 1], self.vertices[i + 2]) {
            self.remove(i + 1);
        }
        if self.len > ClockFit::HULL {
            // Drop the vertex closest to the chord of its neighbours: the hull rises by
            // no more than that anywhere.
            let depth = |k: usize| {
                let (a, q, c) = (self.vertices[k - 1], self.vertices[k], self.vertices[k + 1]);
                a.1 + (c.1 - a.1) * (q.0 - a.0) / (c.0 - a.0) - q.1
            };
            let shallowest = (1..self.len - 1).min_by(|&j, &k| depth(j).total_cmp(&depth(k))).unwrap_or(1);
            self.remove(shallowest);
        }
    }

    /// The vertex lowest under the slope `beta`: the minimum-delay observation if the
    /// skew is `1 + beta`.
    fn lowest(&self, beta: f64) -> (f64, f64) {
        let origin = self.vertices[0].0;
        let height = |v: &(f64, f64)| v.1 - beta * (v.0 - origin);
        self.vertices().iter().copied().min_by(|u, v| height(u).total_cmp(&height(v))).unwrap_or((0.0, 0.0))
    }
}

impl ClockFit {
    /// How many windows the skew is fitted over (16 s with 0.5 s windows).
    pub const WINDOWS: usize = 32;

    /// At most this many observations of a window are kept as candidates for its
    /// minimum: the vertices of its lower convex hull (in simulation 4 to 10 at 100 Hz,
    /// 5 to 14 at 1 kHz; beyond that the vertex nearest the chord of its neighbours
    /// goes).
    pub const HULL: usize = 16;

    /// A window minimum more than this many times the median height of the minima
    /// above the lowest of them is left out of the fit.
    pub const TRIM_FACTOR: f64 = 2.0;

    /// The line is shifted onto the lowest minimum of this many of the latest kept
    /// windows (4 s with 0.5 s windows).
    pub const ENVELOPE_WINDOWS: usize = 8;

    /// Minima less than this high (seconds) above the lowest are never left out: it is
    /// about the resolution of the clocks.
    pub const TRIM_FLOOR: f64 = 1e-6;

    /// At most this many passes (choose the minima, fit, trim) per refit.
    const PASSES: usize = 8;

    /// An estimator with windows of `window` local seconds (0.5 s is a good start: long
    /// enough that most windows hold an observation near the minimum delay, short
    /// enough that `WINDOWS` of them follow the wander of the clocks).
    ///
    /// # Panics
    ///
    /// If `window` is not a positive finite number.
    pub fn new(window: f64) -> Self {
        assert!(window.is_finite() && window > 0.0, "ClockFit window must be positive and finite, not {window}");
        Self {
            window,
            observations: 0,
            origin: 0.0,
            open_start: 0.0,
            open: Hull::EMPTY,
            least: f64::INFINITY,
            ring: [Hull::EMPTY; Self::WINDOWS],
            head: 0,
            len: 0,
            fit: None,
        }
    }

    /// Records that an event stamped `local` on the local time base was stamped
    /// `remote` on the remote clock. Non-finite input is ignored.
    pub fn observe(&mut self, local: f64, remote: f64) {
        let excess = remote - local;
        if !local.is_finite() || !remote.is_finite() || !excess.is_finite() {
            return;
        }
        self.observations += 1;
        if self.observations == 1 {
            self.origin = local;
            self.open_start = local;
        } else if local >= self.open_start + self.window {
            self.close_window();
            let start = self.origin + ((local - self.origin) / self.window).floor() * self.window;
            // Rounding must neither keep the closed window open nor start one after `local`.
            self.open_start = if start > self.open_start && start <= local { start } else { local };
        }
        self.open.insert((local, excess));
        self.least = self.least.min(excess);
    }

    /// The local time at which an event stamped `remote` on the remote clock happened,
    /// taking its delay as the minimum delay. `None` before any observation.
    pub fn to_local(&self, remote: f64) -> Option<f64> {
        let line = self.line()?;
        // remote = local + alpha + beta · (local − centre), solved for local.
        let local = line.centre + (remote - line.centre - line.alpha) / (1.0 + line.beta);
        local.is_finite().then_some(local)
    }

    /// The remote stamp of an event at `local` seen with the minimum delay: the inverse
    /// of [`ClockFit::to_local`]. `None` before any observation.
    pub fn to_remote(&self, local: f64) -> Option<f64> {
        let line = self.line()?;
        let remote = local + line.excess(local);
        remote.is_finite().then_some(remote)
    }

    /// The skew `b`: remote seconds per local second (1 + drift). 1 until two windows
    /// are complete.
    pub fn skew(&self) -> f64 {
        1.0 + self.fit.map_or(0.0, |line| line.beta)
    }

    /// How many observations were taken (non-finite ones are not counted).
    pub fn observations(&self) -> u64 {
        self.observations
    }

    /// The line the mappings use.
    fn line(&self) -> Option<Line> {
        if self.fit.is_some() {
            return self.fit;
        }
        (self.observations > 0).then_some(Line { centre: 0.0, alpha: self.least, beta: 0.0 })
    }

    /// Moves the open window into the ring and refits.
    fn close_window(&mut self) {
        if self.open.len == 0 {
            return;
        }
        if self.len < Self::WINDOWS {
            self.ring[(self.head + self.len) % Self::WINDOWS] = self.open;
            self.len += 1;
        } else {
            self.ring[self.head] = self.open;
            self.head = (self.head + 1) % Self::WINDOWS;
        }
        self.open = Hull::EMPTY;
        if self.len >= 2 {
            self.fit = Some(self.refit());
        }
    }

    /// The windows' minima under the slope `beta`, oldest first.
    fn minima(&self, beta: f64) -> [(f64, f64); Self::WINDOWS] {
        let mut minima = [(0.0, 0.0); Self::WINDOWS];
        for (i, minimum) in minima[..self.len].iter_mut().enumerate() {
            *minimum = self.ring[(self.head + i) % Self::WINDOWS].lowest(beta);
        }
        minima
    }

    /// Least squares over the window minima, trimmed, shifted onto the lower envelope.
    fn refit(&self) -> Line {
        let n = self.len;
        let mut minima = self.minima(self.fit.map_or(0.0, |line| line.beta));
        let mut keep = [true; Self::WINDOWS];
        let mut line = least_squares(&minima[..n], &keep);
        for _ in 0..Self::PASSES {
            let next = self.minima(line.beta);
            let trimmed = trim(&next[..n], &line);
            if next[..n] == minima[..n] && trimmed[..n] == keep[..n] {
                break;
            }
            (minima, keep) = (next, trimmed);
            line = least_squares(&minima[..n], &keep);
        }
        // No observation of the latest kept windows below the line.
        let lowest = self.minima(line.beta)[..n]
            .iter()
            .zip(keep)
            .rev()
            .filter(|(_, kept)| *kept)
            .take(Self::ENVELOPE_WINDOWS)
            .map(|(&(local, excess), _)| excess - line.excess(local))
            .fold(f64::INFINITY, f64::min);
        Line { alpha: line.alpha + lowest, ..line }
    }
}

/// The least-squares line through the kept points, centred on their mean local time.
fn least_squares(points: &[(f64, f64)], keep: &[bool; ClockFit::WINDOWS]) -> Line {
    let kept = || points.iter().zip(keep).filter(|(_, kept)| **kept).map(|(point, _)| *point);
    let (mut count, mut sum_local, mut sum_excess) = (0.0, 0.0, 0.0);
    for (local, excess) in kept() {
        count += 1.0;
        sum_local += local;
        sum_excess += excess;
    }
    let (centre, mean) = (sum_local / count, sum_excess / count);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (local, excess) in kept() {
        sxx += (local - centre) * (local - centre);
        sxy += (local - centre) * (excess - mean);
    }
    let beta = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    Line { centre, alpha: mean, beta }
}

/// Which points lie within the trimming threshold of the lowest one along `line`.
fn trim(points: &[(f64, f64)], line: &Line) -> [bool; ClockFit::WINDOWS] {
    let n = points.len();
    let mut heights = [0.0; ClockFit::WINDOWS];
    for (height, &(local, excess)) in heights.iter_mut().zip(points) {
        *height = excess - line.excess(local);
    }
    let lowest = heights[..n].iter().copied().fold(f64::INFINITY, f64::min);
    for height in &mut heights[..n] {
        *height -= lowest;
    }
    let mut sorted = heights;
    // The upper median: more than half of the points, and at least two, are at or below it.
    let (_, median, _) = sorted[..n].select_nth_unstable_by(n / 2, f64::total_cmp);
    let threshold = (ClockFit::TRIM_FACTOR * *median).max(ClockFit::TRIM_FLOOR);
    let mut keep = [false; ClockFit::WINDOWS];
    for (kept, height) in keep.iter_mut().zip(&heights[..n]) {
        *kept = *height <= threshold;
    }
    keep
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{delay, Remote, SplitMix64, MIN_DELAY};
    use proptest::prelude::*;

    /// What a run measured, after its first `settle` seconds.
    #[derive(Debug, Default)]
    struct Accuracy {
        /// Largest |to_local(remote of an event at t seen with the minimum delay) − t|.
        to_local: f64,
        /// Mean of to_local(…) − t: the bias.
        bias: f64,
        /// Largest |skew − b|.
        skew: f64,
        /// Largest |to_remote(to_local(r)) − r|.
        round_trip: f64,
    }

    /// Feeds `fit` observations of `clock` at `rate` Hz for `seconds` with the delays of
    /// `sim::delay`, and checks after each one, at the observation's local time t,
    /// against the truth: the remote stamp of an event at t seen with the minimum delay
    /// (80 µs) must map back onto t exactly, since the mapping takes the minimum delay
    /// as zero.
    fn run(fit: &mut ClockFit, clock: Remote, rate: f64, seconds: f64, settle: f64, rng: &mut SplitMix64) -> Accuracy {
        let mut accuracy = Accuracy::default();
        let mut count = 0.0;
        let steps = (seconds * rate).round() as u64;
        for k in 0..steps {
            let t = k as f64 / rate;
            fit.observe(t, clock.at(t, delay(rng)));
            if t < settle {
                continue;
            }
            let remote = clock.at(t, MIN_DELAY);
            let local = fit.to_local(remote).unwrap();
            accuracy.to_local = accuracy.to_local.max((local - t).abs());
            accuracy.bias += local - t;
            count += 1.0;
            accuracy.skew = accuracy.skew.max((fit.skew() - clock.skew()).abs());
            let back = fit.to_remote(local).unwrap();
            accuracy.round_trip = accuracy.round_trip.max((back - remote).abs());
        }
        accuracy.bias /= count;
        accuracy
    }

    fn report(name: &str, accuracy: &Accuracy) {
        eprintln!(
            "{name}: to_local within {:.2} µs (bias {:+.2} µs), skew within {:.3} ppm, round trip within {:.1e} s",
            accuracy.to_local * 1e6,
            accuracy.bias * 1e6,
            accuracy.skew * 1e6,
            accuracy.round_trip
        );
    }

    /// A clock with a random offset (±5000 s) and drift (±500 ppm).
    fn random_clock(rng: &mut SplitMix64) -> Remote {
        let offset = rng.uniform() * 1e4 - 5e3;
        let drift = (rng.uniform() * 2.0 - 1.0) * 500e-6;
        Remote { offset, drift }
    }

    #[test]
    fn none_before_any_observation() {
        let fit = ClockFit::new(0.5);
        assert_eq!(fit.to_local(1.0), None);
        assert_eq!(fit.to_remote(1.0), None);
        assert_eq!(fit.skew(), 1.0);
        assert_eq!(fit.observations(), 0);
    }

    #[test]
    #[should_panic(expected = "positive and finite")]
    fn a_window_must_be_positive() {
        ClockFit::new(0.0);
    }

    #[test]
    fn non_finite_input_is_ignored() {
        let mut fit = ClockFit::new(0.5);
        fit.observe(f64::NAN, 1.0);
        fit.observe(0.0, f64::INFINITY);
        fit.observe(f64::NEG_INFINITY, 0.0);
        fit.observe(-f64::MAX, f64::MAX); // finite, but remote − local is not
        assert_eq!(fit.observations(), 0);
        assert_eq!(fit.to_local(1.0), None);
        fit.observe(1.0, 11.0);
        fit.observe(1.1, f64::NAN);
        assert_eq!(fit.observations(), 1);
        assert_eq!(fit.to_local(11.0), Some(1.0));
    }

    #[test]
    fn before_two_windows_skew_is_one_and_offset_is_the_least_so_far() {
        let mut fit = ClockFit::new(0.5);
        fit.observe(0.0, 10.003);
        assert_eq!(fit.to_remote(0.0), Some(10.003));
        fit.observe(0.1, 10.101);
        fit.observe(0.2, 10.205);
        assert_eq!(fit.skew(), 1.0);
        assert!((fit.to_remote(1.0).unwrap() - 11.001).abs() < 1e-12);
        // One window complete: still the least so far, the open window's included.
        fit.observe(0.6, 10.6005);
        assert_eq!(fit.skew(), 1.0);
        assert!((fit.to_local(10.6005).unwrap() - 0.6).abs() < 1e-12);
        // Two complete: their common lower tangent, through (0.1, 10.101) and (0.6, 10.6005).
        fit.observe(1.0, 11.002);
        assert!((fit.skew() - (10.6005 - 10.101) / 0.5).abs() < 1e-9, "skew {}", fit.skew());
        assert!((fit.to_remote(0.6).unwrap() - 10.6005).abs() < 1e-12);
        assert!((fit.to_remote(0.1).unwrap() - 10.101).abs() < 1e-12);
        assert_eq!(fit.observations(), 5);
    }

    /// The first fit, from two windows, is their common lower tangent: no observation
    /// below it and each window touching it, whatever the drift.
    #[test]
    fn the_first_fit_is_the_lower_tangent_of_two_windows() {
        for (seed, drift) in [(1, 500e-6), (2, -500e-6), (3, 0.0), (4, 123e-6)] {
            let mut rng = SplitMix64(seed);
            let clock = Remote { offset: 3.0, drift };
            let mut fit = ClockFit::new(0.5);
            let observations: Vec<(f64, f64)> =
                (0..100).map(|k| k as f64 / 100.0).map(|t| (t, clock.at(t, delay(&mut rng)))).collect();
            for &(local, remote) in &observations {
                fit.observe(local, remote);
            }
            fit.observe(1.0, clock.at(1.0, 1.0)); // closes the second window
            let heights: Vec<f64> = observations.iter().map(|&(l, r)| r - fit.to_remote(l).unwrap()).collect();
            let (first, second) = heights.split_at(50);
            let lowest = |h: &[f64]| h.iter().copied().fold(f64::INFINITY, f64::min);
            assert!(
                lowest(first).abs() < 1e-12 && lowest(second).abs() < 1e-12,
                "{} {}",
                lowest(first),
                lowest(second)
            );
        }
    }

    /// The acceptance run: offset 12.3 s, drift +200 ppm and −350 ppm, delays of 80 µs
    /// plus exponential jitter (mean 300 µs) plus 5 ms for 1 %, 100 Hz for 60 s,
    /// checked from 2 s on. The same noise for both drifts: since each window's
    /// minimum is chosen under the fitted skew, the errors must come out the same.
    #[test]
    fn synthetic_board_at_100_hz() {
        let mut results = vec![];
        for drift in [200e-6, -350e-6] {
            let mut fit = ClockFit::new(0.5);
            let clock = Remote { offset: 12.3, drift };
            let accuracy = run(&mut fit, clock, 100.0, 60.0, 2.0, &mut SplitMix64(1));
            report(&format!("100 Hz, drift {:+} ppm, from 2 s", drift * 1e6), &accuracy);
            assert!(accuracy.to_local < 30e-6, "{accuracy:?}");
            assert!(accuracy.skew < 20e-6, "{accuracy:?}");
            assert!(accuracy.round_trip < 1e-9, "{accuracy:?}");
            assert_eq!(fit.observations(), 6000);
            results.push(accuracy);
        }
        // The same to the skew's difference: an error in local time is one in remote time over b.
        assert!((results[0].to_local - results[1].to_local).abs() < 1e-3 * results[0].to_local, "{results:?}");
        assert!((results[0].skew - results[1].skew).abs() < 1e-9, "{results:?}");
    }

    /// The acceptance run's conditions over 400 random clocks and noise: from 5 s on,
    /// every run is within the bounds; from 2 s on, where the fit rests on four to ten
    /// windows, a few per cent may not be (a window with no observation near the
    /// minimum delay, see the type's documentation), but none by much.
    #[test]
    fn many_clocks_at_100_hz() {
        let runs = 400;
        let (mut from_2, mut from_5, mut skew_2, mut skew_5) = (vec![], vec![], vec![], vec![]);
        for seed in 0..runs {
            let mut rng = SplitMix64(1000 + seed);
            let clock = random_clock(&mut rng);
            let mut fit = ClockFit::new(0.5);
            let early = run(&mut fit, clock, 100.0, 5.0, 2.0, &mut rng);
            // Continue the same run from 5 s.
            let mut late = Accuracy::default();
            for k in 500..3000 {
                let t = k as f64 / 100.0;
                fit.observe(t, clock.at(t, delay(&mut rng)));
                late.to_local = late.to_local.max((fit.to_local(clock.at(t, MIN_DELAY)).unwrap() - t).abs());
                late.skew = late.skew.max((fit.skew() - clock.skew()).abs());
            }
            from_2.push(early.to_local.max(late.to_local));
            skew_2.push(early.skew.max(late.skew));
            from_5.push(late.to_local);
            skew_5.push(late.skew);
        }
        let describe = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            let n = v.len();
            (v[n / 2] * 1e6, v[n * 99 / 100] * 1e6, v[n - 1] * 1e6)
        };
        let over = |v: &[f64], bound: f64| v.iter().filter(|&&e| e > bound).count();
        let (over_2, over_skew_2) = (over(&from_2, 30e-6), over(&skew_2, 20e-6));
        let stats = [describe(&mut from_2), describe(&mut from_5), describe(&mut skew_2), describe(&mut skew_5)];
        for (name, (median, p99, max)) in
            ["to_local from 2 s, µs", "to_local from 5 s, µs", "skew from 2 s, ppm", "skew from 5 s, ppm"]
                .iter()
                .zip(stats)
        {
            eprintln!("{runs} clocks, {name}: median {median:.2}, 99 % {p99:.2}, worst {max:.2}");
        }
        eprintln!("{runs} clocks from 2 s: {over_2} beyond 30 µs, {over_skew_2} beyond 20 ppm");
        assert!(stats[1].2 < 30.0 && stats[3].2 < 20.0, "from 5 s: {stats:?}");
        assert!(over_2 <= runs as usize / 50 && over_skew_2 <= runs as usize / 50, "{over_2} {over_skew_2}");
        assert!(stats[0].2 < 60.0 && stats[2].2 < 40.0, "from 2 s: {stats:?}");
    }

    /// Use (b): scans at 1 kHz against a monotonic clock a day after boot.
    #[test]
    fn scan_clock_against_monotonic_clock() {
        let mut fit = ClockFit::new(0.5);
        let clock = Remote { offset: 86_400.123_456, drift: -480e-6 };
        let accuracy = run(&mut fit, clock, 1000.0, 30.0, 2.0, &mut SplitMix64(11));
        report("1 kHz, monotonic clock, from 2 s", &accuracy);
        assert!(accuracy.to_local < 5e-6, "{accuracy:?}");
        assert!(accuracy.skew < 5e-6, "{accuracy:?}");
        assert!(accuracy.round_trip < 1e-9, "{accuracy:?}");
    }

    /// Five observations a window: the least-squares intercept would sit some 60 µs
    /// above the envelope (the mean excess of a window minimum), which would map
    /// events 60 µs early; the envelope does not.
    #[test]
    fn sparse_observations_stay_on_the_envelope() {
        let mut rng = SplitMix64(3);
        let (mut worst, mut bias): (f64, f64) = (0.0, 0.0);
        for _ in 0..20 {
            let mut fit = ClockFit::new(0.5);
            let accuracy = run(&mut fit, random_clock(&mut rng), 10.0, 120.0, 20.0, &mut rng);
            worst = worst.max(accuracy.to_local);
            bias = bias.max(accuracy.bias.abs());
        }
        eprintln!(
            "10 Hz, 20 clocks, from 20 s: to_local within {:.2} µs, bias within {:.2} µs",
            worst * 1e6,
            bias * 1e6
        );
        assert!(bias < 20e-6, "{bias}");
        assert!(worst < 100e-6, "{worst}");
    }

    /// Whole windows in which every observation is 5 ms late, alone and three seconds
    /// of them, are trimmed from the fit.
    #[test]
    fn windows_of_late_observations_are_trimmed() {
        let mut fit = ClockFit::new(0.5);
        let clock = Remote { offset: 12.3, drift: -350e-6 };
        let mut rng = SplitMix64(5);
        let (mut worst, mut worst_skew): (f64, f64) = (0.0, 0.0);
        for k in 0..6000 {
            let t = k as f64 / 100.0;
            let late = matches!((t / 0.5) as u64, 20 | 37 | 38 | 60..=65 | 90);
            fit.observe(t, clock.at(t, delay(&mut rng) + if late { 5e-3 } else { 0.0 }));
            if t >= 2.0 {
                worst = worst.max((fit.to_local(clock.at(t, MIN_DELAY)).unwrap() - t).abs());
                worst_skew = worst_skew.max((fit.skew() - clock.skew()).abs());
            }
        }
        eprintln!(
            "late windows, from 2 s: to_local within {:.2} µs, skew within {:.3} ppm",
            worst * 1e6,
            worst_skew * 1e6
        );
        assert!(worst < 30e-6, "{worst}");
        assert!(worst_skew < 20e-6, "{worst_skew}");
    }

    /// The clocks wander: the drift ramps from +200 to +206 ppm over a minute (a fast
    /// thermal transient for a crystal).
    #[test]
    fn follows_a_wandering_skew() {
        let mut fit = ClockFit::new(0.5);
        let mut rng = SplitMix64(9);
        let (mut worst, mut worst_skew): (f64, f64) = (0.0, 0.0);
        // drift(t) = 200 ppm + 0.1 ppm/s · t, so remote = 12.3 + t + 200e-6 t + 0.05e-6 t².
        let remote = |t: f64| 12.3 + t + 200e-6 * t + 0.05e-6 * t * t;
        for k in 0..6000 {
            let t = k as f64 / 100.0;
            fit.observe(t, remote(t) + delay(&mut rng));
            if t >= 2.0 {
                worst = worst.max((fit.to_local(remote(t) + MIN_DELAY).unwrap() - t).abs());
                worst_skew = worst_skew.max((fit.skew() - (1.0 + 200e-6 + 0.1e-6 * t)).abs());
            }
        }
        eprintln!(
            "wandering skew, from 2 s: to_local within {:.2} µs, skew within {:.3} ppm",
            worst * 1e6,
            worst_skew * 1e6
        );
        assert!(worst < 30e-6, "{worst}");
        assert!(worst_skew < 20e-6, "{worst_skew}");
    }

    /// Observations taken out of order (a report overtaking another) change nothing.
    #[test]
    fn reordered_observations() {
        let mut fit = ClockFit::new(0.5);
        let clock = Remote { offset: 12.3, drift: 200e-6 };
        let mut rng = SplitMix64(13);
        let mut pending = None;
        let mut worst: f64 = 0.0;
        for k in 0..6000 {
            let t = k as f64 / 100.0;
            let observation = (t, clock.at(t, delay(&mut rng)));
            if rng.uniform() < 0.05 && pending.is_none() {
                pending = Some(observation);
                continue;
            }
            fit.observe(observation.0, observation.1);
            if let Some((local, remote)) = pending.take() {
                fit.observe(local, remote);
            }
            if t >= 2.0 {
                worst = worst.max((fit.to_local(clock.at(t, MIN_DELAY)).unwrap() - t).abs());
            }
        }
        assert!(worst < 30e-6, "{worst}");
        assert_eq!(fit.observations(), 6000 - pending.map_or(0, |_| 1));
    }

    /// Observations stop for six seconds (the bus is down) and start again.
    #[test]
    fn a_gap_in_the_observations() {
        let mut fit = ClockFit::new(0.5);
        let clock = Remote { offset: 12.3, drift: -350e-6 };
        let mut rng = SplitMix64(17);
        let mut worst: f64 = 0.0;
        for k in (0..2000).chain(2600..6000) {
            let t = k as f64 / 100.0;
            fit.observe(t, clock.at(t, delay(&mut rng)));
            if t >= 2.0 {
                worst = worst.max((fit.to_local(clock.at(t, MIN_DELAY)).unwrap() - t).abs());
            }
        }
        assert!(worst < 30e-6, "{worst}");
    }

    #[test]
    fn round_trip_is_the_identity() {
        let mut fit = ClockFit::new(0.5);
        let clock = Remote { offset: 12.3, drift: -350e-6 };
        run(&mut fit, clock, 100.0, 10.0, 10.0, &mut SplitMix64(1));
        let mut rng = SplitMix64(2);
        for _ in 0..10_000 {
            let local = rng.uniform() * 4000.0 - 100.0;
            let there = fit.to_remote(local).unwrap();
            assert!((fit.to_local(there).unwrap() - local).abs() < 1e-9, "{local}");
            let remote = rng.uniform() * 4000.0 - 100.0;
            let back = fit.to_local(remote).unwrap();
            assert!((fit.to_remote(back).unwrap() - remote).abs() < 1e-9, "{remote}");
        }
    }

    /// The points of `points` on their lower convex hull, by brute force.
    fn lower_hull(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let mut hull: Vec<(f64, f64)> = points
            .iter()
            .copied()
            .filter(|&q| {
                let lowest_at_x = points.iter().all(|p| p.0 != q.0 || p.1 >= q.1);
                let on_or_above_a_chord =
                    points.iter().any(|&a| points.iter().any(|&c| a.0 < q.0 && q.0 < c.0 && !below(a, q, c)));
                lowest_at_x && !on_or_above_a_chord
            })
            .collect();
        hull.sort_by(|a, b| a.0.total_cmp(&b.0));
        hull.dedup();
        hull
    }

    #[test]
    fn a_hull_is_the_lower_convex_hull_whatever_the_order() {
        let mut rng = SplitMix64(21);
        for _ in 0..2000 {
            let n = 1 + (rng.next_u64() % 12) as usize;
            // Few distinct x, so that equal x happen too.
            let points: Vec<(f64, f64)> =
                (0..n).map(|_| ((rng.next_u64() % 20) as f64 * 0.01, rng.exponential(1.0))).collect();
            let mut hull = Hull::EMPTY;
            for &p in &points {
                hull.insert(p);
            }
            assert_eq!(hull.vertices(), lower_hull(&points).as_slice(), "{points:?}");
        }
    }

    /// The worst case for the cap: every observation on the hull (in the simulations a
    /// window's hull has 4 to 10 vertices at 100 Hz, 5 to 14 at 1 kHz).
    #[test]
    fn a_full_hull_is_pruned_where_it_matters_least() {
        // Every point of a parabola is on its lower hull.
        let points: Vec<(f64, f64)> = (0..200).map(|k| k as f64 / 200.0).map(|x| (x, x * x)).collect();
        let mut hull = Hull::EMPTY;
        for &p in &points {
            hull.insert(p);
        }
        assert_eq!(hull.len, ClockFit::HULL);
        // The lowest point under any slope the parabola supports is still nearly found.
        for k in 0..=100 {
            let beta = 2.0 * k as f64 / 100.0;
            let height = |p: (f64, f64)| p.1 - beta * p.0;
            let truth = points.iter().copied().map(height).fold(f64::INFINITY, f64::min);
            let found = height(hull.lowest(beta));
            // 16 evenly spaced vertices would be within 1.1e-3; greedy pruning in
            // arrival order leaves wider gaps, but within a few times that.
            assert!(found >= truth && found - truth < 1e-2, "beta {beta}: {found} vs {truth}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// The acceptance run's bounds for any clock and noise, from 5 s on (from 2 s
        /// see `many_clocks_at_100_hz`).
        #[test]
        fn any_offset_drift_and_noise(
            offset in -5000.0f64..5000.0,
            drift in -500e-6f64..500e-6,
            seed in any::<u64>(),
        ) {
            let mut fit = ClockFit::new(0.5);
            let clock = Remote { offset, drift };
            let accuracy = run(&mut fit, clock, 100.0, 30.0, 5.0, &mut SplitMix64(seed));
            prop_assert!(accuracy.to_local < 30e-6, "{:?}", accuracy);
            prop_assert!(accuracy.skew < 20e-6, "{:?}", accuracy);
            prop_assert!(accuracy.round_trip < 1e-9, "{:?}", accuracy);
        }
    }
}
