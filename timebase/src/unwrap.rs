//! [`Unwrap32`]: continuous seconds from a wrapping microsecond counter.

/// Turns a wrapping `u32` microsecond counter (a booster board's time, which wraps every
/// 2³² µs = 4294.967296 s) into continuous seconds.
///
/// Each reading is taken relative to the previous one as a signed 32-bit difference, so
/// a step forward across the wrap continues the count, and a small step backward (a
/// frame reordered on the bus or in a queue) gives that frame's earlier time instead of
/// inventing a wrap. The first reading is the counter's own value: `us · 10⁻⁶` s.
/// Readings must come less than 2³¹ µs (35.8 minutes) apart, or a wrap is missed.
///
/// The count is kept as an integer, so the result is exact to the microsecond however
/// long the run.
#[derive(Clone, Debug, Default)]
pub struct Unwrap32 {
    /// The previous reading, and the microseconds it stands for.
    last: Option<(u32, i64)>,
}

impl Unwrap32 {
    /// An unwrapper that has seen no reading yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The time of the reading `us`, in seconds.
    pub fn seconds(&mut self, us: u32) -> f64 {
        let total = match self.last {
            None => i64::from(us),
            Some((last, total)) => total + i64::from(us.wrapping_sub(last) as i32),
        };
        self.last = Some((us, total));
        total as f64 / 1e6
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SplitMix64;
    use proptest::prelude::*;

    /// The wrap, 2³² µs.
    const WRAP: f64 = 4294.967296;

    #[test]
    fn first_reading_is_the_counter_itself() {
        assert_eq!(Unwrap32::new().seconds(1_500_000), 1.5);
        assert_eq!(Unwrap32::new().seconds(0), 0.0);
    }

    #[test]
    fn across_the_wrap() {
        let mut unwrap = Unwrap32::new();
        let before = u32::MAX - 2_499; // 4294.964796 s
        assert!((unwrap.seconds(before) - 4294.964796).abs() < 1e-9);
        assert!((unwrap.seconds(u32::MAX) - (WRAP - 1e-6)).abs() < 1e-9);
        assert!((unwrap.seconds(0) - WRAP).abs() < 1e-9);
        assert!((unwrap.seconds(2_704) - (WRAP + 0.002704)).abs() < 1e-9);
        // A second wrap, in 1 s steps: 4295 steps of 10⁶ µs take the counter round once more.
        let mut us = 2_704u32;
        let mut previous = WRAP + 0.002704;
        for _ in 0..4295 {
            us = us.wrapping_add(1_000_000);
            let seconds = unwrap.seconds(us);
            assert!((seconds - previous - 1.0).abs() < 1e-9, "{seconds} after {previous}");
            previous = seconds;
        }
        assert!(us < 1_000_000, "the counter did wrap again");
        assert!((previous - (WRAP + 0.002704 + 4295.0)).abs() < 1e-9);
    }

    #[test]
    fn a_reordered_frame_is_not_a_wrap() {
        let mut unwrap = Unwrap32::new();
        assert_eq!(unwrap.seconds(10_000_000), 10.0);
        assert_eq!(unwrap.seconds(10_002_000), 10.002);
        assert_eq!(unwrap.seconds(10_001_000), 10.001); // arrived late
        assert_eq!(unwrap.seconds(10_003_000), 10.003);
        // And across the wrap: a frame from just before it arrives just after.
        let mut unwrap = Unwrap32::new();
        unwrap.seconds(u32::MAX - 999);
        let after = unwrap.seconds(500);
        let late = unwrap.seconds(u32::MAX - 499);
        let next = unwrap.seconds(1_500);
        assert!((after - (WRAP + 0.0005)).abs() < 1e-9, "{after}");
        assert!((late - (WRAP - 0.0005)).abs() < 1e-9, "{late}");
        assert!((next - (WRAP + 0.0015)).abs() < 1e-9, "{next}");
    }

    #[test]
    fn a_day_of_readings_matches_a_wide_counter() {
        let mut rng = SplitMix64(42);
        let mut unwrap = Unwrap32::new();
        let mut truth: u64 = 4_000_000_000;
        for _ in 0..100_000 {
            truth += rng.next_u64() % 2_000_000; // up to 2 s between frames
            assert_eq!(unwrap.seconds(truth as u32), truth as f64 / 1e6);
        }
        assert!(truth > 20 * (1u64 << 32), "twenty wraps at least: {truth}");
    }

    proptest! {
        /// Any start, steps forward and small steps back: always the wide counter's time.
        #[test]
        fn matches_a_wide_counter(start in any::<u32>(), steps in proptest::collection::vec(-5_000i64..100_000_000, 1..200)) {
            let mut unwrap = Unwrap32::new();
            let mut truth = i64::from(start);
            prop_assert_eq!(unwrap.seconds(start), truth as f64 / 1e6);
            for step in steps {
                truth += step;
                prop_assert_eq!(unwrap.seconds(truth as u32), truth as f64 / 1e6);
            }
        }
    }
}
