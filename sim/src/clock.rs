//! Clocks for the simulator's own timing figures (MPC solve times, benchmark phases).
//!
//! A leaf module: it depends on nothing in the crate, so the MPC can time itself without
//! reaching into the benchmarks. Readings are for reporting only; no simulated quantity
//! ever depends on them.

use std::time::Instant;

/// CPU time consumed by the calling thread (s); 0 where unsupported. Unlike wall time it
/// excludes time the thread spent preempted, which dominates the tail on a loaded machine.
pub fn thread_cpu_seconds() -> f64 {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec; the call has no other effects.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if rc == 0 {
            return ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9;
        }
    }
    0.0
}

/// A running measurement of wall time and thread CPU time.
#[derive(Debug, Clone, Copy)]
pub struct Stopwatch {
    wall: Instant,
    cpu: f64,
}

impl Stopwatch {
    /// Starts both clocks now.
    pub fn start() -> Stopwatch {
        Stopwatch {
            wall: Instant::now(),
            cpu: thread_cpu_seconds(),
        }
    }

    /// (wall seconds, thread CPU seconds) since [`Stopwatch::start`].
    pub fn elapsed(&self) -> (f64, f64) {
        (
            self.wall.elapsed().as_secs_f64(),
            thread_cpu_seconds() - self.cpu,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_clocks_advance_with_work() {
        let sw = Stopwatch::start();
        let mut acc = 0u64;
        for i in 0..2_000_000u64 {
            acc = acc.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
        std::hint::black_box(acc);
        let (wall, cpu) = sw.elapsed();
        assert!(wall > 0.0);
        #[cfg(unix)]
        assert!(cpu > 0.0 && cpu < wall + 0.05, "cpu {cpu} wall {wall}");
    }
}
