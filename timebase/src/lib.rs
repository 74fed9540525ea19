//! Maps a remote clock onto the daemon's time base from one-way observations.
//!
//! The daemon's time base is the acquisition's scan clock: seconds since the first
//! sample. Two other clocks have to be placed on it:
//!
//! - the booster boards on CAN stamp what they do with their own board time (a wrapping
//!   `u32` microsecond counter). The daemon knows when, on its time base, it sent
//!   command N, and the board reports the board time at which it received command N;
//! - the DAQ card's scan clock against the CPU's monotonic clock: scan k is acquired at
//!   k · 1 ms on the scan clock, and the daemon sees it arrive later on the monotonic
//!   clock.
//!
//! In both cases an observation is a pair (local, remote) of the same event, related by
//! `remote = a + b · local + d`: `a` is the offset, `b = 1 + drift` the skew (crystals
//! differ by up to a few hundred ppm, and 500 ppm is already 5 ms after 10 s), and
//! `d ≥ 0` the delay between the two stamps: bus transfer, scheduling, DMA latency.
//! That delay is mostly near its minimum, with a long tail and occasional outliers of
//! milliseconds, so averaging the observations would put the clock wherever the average
//! delay happens to be that second. What is stable is the *lower envelope*: the
//! observations with the least delay. [`ClockFit`] fits a line to it over a sliding
//! window of recent time, so that the slow wander of `a` and `b` is followed, in fixed
//! memory and a bounded number of operations per call, because it runs inside the
//! 1 kHz control loop.
//!
//! One-way observations cannot tell the minimum delay from the offset: a board that is
//! 12.3 s ahead and always 80 µs away looks exactly like one 12.30008 s ahead and 0 µs
//! away. The mapping therefore takes the minimum delay as zero: a remote stamp is
//! placed where it would be had it been seen with the least delay observed. For the
//! uses above that is the right reading (the minimum transfer time is part of how the
//! bench works, the variable part is what the fit must not follow).
//!
//! [`Unwrap32`] turns the boards' wrapping microsecond counter (it wraps every
//! 4294.967296 s, 71.6 minutes) into continuous seconds, so a run longer than that
//! stays on one line.
//!
//! Nothing here allocates or panics on bad observations: non-finite input is ignored.
//!
//! ```
//! use timebase::{ClockFit, Unwrap32};
//!
//! let mut board = Unwrap32::new();
//! let mut fit = ClockFit::new(0.5);
//! // Command N sent at `sent` s on the daemon's time base, received by the board at
//! // its time `received_us`: here a board 12.3 s ahead, 200 ppm fast, 80 µs away.
//! for n in 0..1000u32 {
//!     let sent = f64::from(n) * 0.01;
//!     let received_us = (12.3e6 + sent * 1.0002e6 + 80.0) as u32;
//!     fit.observe(sent, board.seconds(received_us));
//! }
//! // A board event stamped 20.3 s board time happened at about 8 s on the time base.
//! let local = fit.to_local(20.3 + 80e-6).unwrap();
//! assert!((local - 8.0 / 1.0002).abs() < 2e-6, "{local}");
//! assert!((fit.skew() - 1.0002).abs() < 1e-6);
//! ```

mod fit;
mod unwrap;

pub use fit::ClockFit;
pub use unwrap::Unwrap32;

/// Deterministic pseudo-random numbers and a synthetic remote clock for the tests.
#[cfg(test)]
pub(crate) mod sim {
    /// splitmix64 (Steele, Lea & Flood 2014): tiny, and good enough for test noise.
    pub struct SplitMix64(pub u64);

    impl SplitMix64 {
        pub fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in [0, 1).
        pub fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
        }

        /// Exponential with the given mean.
        pub fn exponential(&mut self, mean: f64) -> f64 {
            -mean * (1.0 - self.uniform()).ln()
        }
    }

    /// A remote clock `remote = offset + (1 + drift) · local + delay`.
    #[derive(Clone, Copy, Debug)]
    pub struct Remote {
        pub offset: f64,
        pub drift: f64,
    }

    impl Remote {
        pub fn skew(&self) -> f64 {
            1.0 + self.drift
        }

        /// The remote stamp of an event at `local` seen with delay `delay`.
        pub fn at(&self, local: f64, delay: f64) -> f64 {
            self.offset + self.skew() * local + delay
        }
    }

    /// The minimum delay of the synthetic bus.
    pub const MIN_DELAY: f64 = 80e-6;

    /// A delay of the synthetic bus: 80 µs, plus exponential jitter with a mean of
    /// 300 µs, plus 5 ms for 1 % of the observations.
    pub fn delay(rng: &mut SplitMix64) -> f64 {
        let outlier = if rng.uniform() < 0.01 { 5e-3 } else { 0.0 };
        MIN_DELAY + rng.exponential(300e-6) + outlier
    }
}
