//! The pose stream of each rigid body: its last pose, when it came, and the speed
//! estimated from the stamps of the recent ones.

use std::collections::VecDeque;
use std::time::Instant;

/// One body's recent poses (lab frame).
#[derive(Debug, Default, Clone)]
pub struct Track {
    /// `(stamp s, x, y, yaw)`, oldest first, covering at least the window.
    history: VecDeque<(f64, f64, f64, f64)>,
    /// When the last pose was read.
    pub received: Option<Instant>,
}

impl Track {
    /// Adds a pose stamped `t`; keeps what a `window`-second estimate needs.
    pub fn push(&mut self, t: f64, x: f64, y: f64, yaw: f64, at: Instant, window: f64) {
        if self.history.back().is_some_and(|b| t <= b.0) {
            // An older or repeated stamp (a new episode's clock, a duplicate): restart.
            self.history.clear();
        }
        self.history.push_back((t, x, y, yaw));
        while self.history.len() > 2 && t - self.history[1].0 >= window {
            self.history.pop_front();
        }
        self.received = Some(at);
    }

    /// The last pose `(x, y, yaw)`.
    pub fn pose(&self) -> Option<(f64, f64, f64)> {
        self.history.back().map(|&(_, x, y, yaw)| (x, y, yaw))
    }

    /// Speed along the heading (lab units per second): displacement over the window
    /// projected on the last yaw; 0 with fewer than two poses.
    pub fn speed(&self) -> f64 {
        let (Some(a), Some(b)) = (self.history.front(), self.history.back()) else {
            return 0.0;
        };
        let dt = b.0 - a.0;
        if dt <= 0.0 {
            return 0.0;
        }
        ((b.1 - a.1) * b.3.cos() + (b.2 - a.2) * b.3.sin()) / dt
    }

    /// Whether the last pose is older than `timeout` seconds at `now` (or none came).
    pub fn stale(&self, now: Instant, timeout: f64) -> bool {
        self.received
            .is_none_or(|r| now.saturating_duration_since(r).as_secs_f64() > timeout)
    }

    /// Forgets everything (a new episode).
    pub fn clear(&mut self) {
        *self = Track::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_from_stamps_and_staleness() {
        let now = Instant::now();
        let mut t = Track::default();
        assert!(t.stale(now, 0.1));
        for k in 0..40 {
            let s = k as f64 * 0.005;
            t.push(s, 3.0 * s, 0.0, 0.0, now, 0.05);
        }
        assert!((t.speed() - 3.0).abs() < 1e-9, "{}", t.speed());
        assert!(t.history.len() <= 12);
        assert!(!t.stale(now, 0.1));
        assert!(t.stale(now + std::time::Duration::from_millis(150), 0.1));
        t.push(0.0, 0.0, 0.0, 0.0, now, 0.05);
        assert_eq!(t.speed(), 0.0, "a clock that went back starts over");
    }
}
