//! Real-time privileges for the loop thread: SCHED_FIFO, locked memory, a CPU of its
//! own. Each is asked for and the outcome reported (the recording gets a `note` for
//! every grant and a `warning` for every refusal): on an unprivileged account or a
//! shared VM they are refused, and the loop runs anyway.

use recording::{Event, EventKind};

/// SCHED_FIFO priority asked for (below the kernel's own threads at 99).
pub const FIFO_PRIORITY: i32 = 80;

/// The outcome of one request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// What was asked (`"sched_fifo"`, `"mlockall"`, `"cpu_affinity"`).
    pub what: &'static str,
    /// Granted, or refused with the OS's reason.
    pub result: Result<String, String>,
}

impl Outcome {
    /// The recording event for this outcome.
    pub fn event(&self) -> Event {
        match &self.result {
            Ok(detail) => {
                Event::new(0.0, EventKind::Note, self.what).with("granted", true).with("detail", detail.as_str())
            }
            Err(reason) => {
                Event::new(0.0, EventKind::Warning, self.what).with("granted", false).with("reason", reason.as_str())
            }
        }
    }
}

fn os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Asks for SCHED_FIFO, mlockall and pinning to the last CPU, for the calling thread.
pub fn request_for_current_thread() -> Vec<Outcome> {
    let mut out = Vec::with_capacity(3);
    // SAFETY: plain system calls on the calling thread with valid arguments.
    unsafe {
        let param = libc::sched_param { sched_priority: FIFO_PRIORITY };
        let r = libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param);
        out.push(Outcome {
            what: "sched_fifo",
            result: if r == 0 {
                Ok(format!("priority {FIFO_PRIORITY}"))
            } else {
                Err(std::io::Error::from_raw_os_error(r).to_string())
            },
        });
        let r = libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE);
        out.push(Outcome {
            what: "mlockall",
            result: if r == 0 { Ok("current and future pages".into()) } else { Err(os_error()) },
        });
        let n = libc::sysconf(libc::_SC_NPROCESSORS_ONLN).max(1) as usize;
        let cpu = n - 1;
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        let r = libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        out.push(Outcome {
            what: "cpu_affinity",
            result: if r == 0 { Ok(format!("cpu {cpu} of {n}")) } else { Err(os_error()) },
        });
    }
    out
}

/// Absolute deadlines on `CLOCK_MONOTONIC` (the clock of [`std::time::Instant`] on
/// Linux): the loop sleeps with `clock_nanosleep(TIMER_ABSTIME)` until start + t, so
/// a late wake-up never shifts the following deadlines and no duration is computed
/// between reading the clock and going to sleep.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    start: std::time::Instant,
    start_ts: libc::timespec,
}

impl Pacer {
    /// Deadlines counted from now.
    pub fn start() -> Pacer {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: clock_gettime writes one timespec we own.
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
        Pacer { start: std::time::Instant::now(), start_ts: ts }
    }

    /// The start, as an [`Instant`](std::time::Instant).
    pub fn origin(&self) -> std::time::Instant {
        self.start
    }

    /// Seconds since the start.
    pub fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Sleeps until start + `t` [s] (returns at once if that has passed).
    pub fn wait_until(&self, t: f64) {
        let ns = (t.max(0.0) * 1e9).round() as i64;
        let total = self.start_ts.tv_nsec + ns % 1_000_000_000;
        let deadline = libc::timespec {
            tv_sec: self.start_ts.tv_sec
                + (ns / 1_000_000_000) as libc::time_t
                + (total / 1_000_000_000) as libc::time_t,
            tv_nsec: total % 1_000_000_000,
        };
        loop {
            // SAFETY: clock_nanosleep reads one timespec we own; no remainder is asked for.
            let r = unsafe {
                libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &deadline, std::ptr::null_mut())
            };
            if r != libc::EINTR {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pacer_never_wakes_before_its_deadline() {
        let p = Pacer::start();
        for k in 1..=20 {
            let t = k as f64 * 1e-3;
            p.wait_until(t);
            assert!(p.elapsed() >= t, "woke at {} before {t}", p.elapsed());
        }
        // A deadline in the past returns at once.
        let before = p.elapsed();
        p.wait_until(0.0);
        assert!(p.elapsed() - before < 0.5);
    }
}
