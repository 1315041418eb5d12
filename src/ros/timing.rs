//! Timing of the nodes' loops: sleeping to absolute deadlines (a relative sleep after the work
//! drifts without bound) and percentiles of periods and latencies over a recent window, for
//! `/diagnostics` and the measurement commands.

use std::time::{Duration, Instant};

/// The system clock [ns since the epoch], as DDS source timestamps are (0 before the epoch).
pub fn wall_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// Sleeps until `deadline` (returns at once if it has passed).
pub fn sleep_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now {
        std::thread::sleep(deadline - now);
    }
}

/// The last `capacity` samples of a quantity, with percentiles.
#[derive(Debug, Clone)]
pub struct Window {
    samples: Vec<f64>,
    next: usize,
    capacity: usize,
    count: u64,
    max: f64,
}

impl Window {
    /// An empty window of the last `capacity` samples (at least 1).
    pub fn new(capacity: usize) -> Self {
        Window {
            samples: Vec::with_capacity(capacity),
            next: 0,
            capacity: capacity.max(1),
            count: 0,
            max: f64::NEG_INFINITY,
        }
    }

    /// Adds a sample, replacing the oldest when the window is full.
    pub fn push(&mut self, v: f64) {
        if self.samples.len() < self.capacity {
            self.samples.push(v);
        } else {
            self.samples[self.next] = v;
        }
        self.next = (self.next + 1) % self.capacity;
        self.count += 1;
        self.max = self.max.max(v);
    }

    /// Samples ever pushed.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Largest sample ever pushed.
    pub fn max(&self) -> Option<f64> {
        (self.count > 0).then_some(self.max)
    }

    /// The `p`-th percentile (0..=100) of the window, nearest rank.
    pub fn percentile(&self, p: f64) -> Option<f64> {
        if self.samples.is_empty() {
            return None;
        }
        let mut sorted = self.samples.clone();
        sorted.sort_by(f64::total_cmp);
        let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
        Some(sorted[rank.clamp(1, sorted.len()) - 1])
    }

    /// p50, p99 and max of a window of seconds, as `/diagnostics` reports them.
    pub fn percentiles(&self) -> crate::nodes::diagnostics::Percentiles {
        crate::nodes::diagnostics::Percentiles(
            match (self.percentile(50.0), self.percentile(99.0), self.max()) {
                (Some(a), Some(b), Some(c)) => Some([a, b, c]),
                _ => None,
            },
        )
    }
}

/// The deviations of a periodic event from its period [s].
#[derive(Debug, Clone)]
pub struct PeriodStats {
    period: f64,
    last: Option<Instant>,
    /// Deviations |interval - period| of the recent intervals [s].
    pub deviation: Window,
}

impl PeriodStats {
    /// For events every `period` [s], keeping the last `window` deviations.
    pub fn new(period: f64, window: usize) -> Self {
        PeriodStats {
            period,
            last: None,
            deviation: Window::new(window),
        }
    }

    /// The event happened now.
    pub fn tick(&mut self, now: Instant) {
        if let Some(last) = self.last {
            let dt = now.duration_since(last).as_secs_f64();
            self.deviation.push((dt - self.period).abs());
        }
        self.last = Some(now);
    }

    /// Time since the last event.
    pub fn since_last(&self, now: Instant) -> Option<Duration> {
        self.last.map(|l| now.duration_since(l))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_window() {
        let mut w = Window::new(100);
        for i in 1..=200 {
            w.push(i as f64);
        }
        // Only the last 100 (101..=200) are kept; the maximum is of all.
        assert_eq!(w.percentile(50.0), Some(150.0));
        assert_eq!(w.percentile(99.0), Some(199.0));
        assert_eq!(w.percentile(100.0), Some(200.0));
        assert_eq!(w.count(), 200);
        assert_eq!(Window::new(4).percentile(50.0), None);
    }

    #[test]
    fn the_percentiles_as_diagnostics_report_them() {
        let mut w = Window::new(10);
        for s in [0.001, 0.002, 0.040] {
            w.push(s);
        }
        assert_eq!(w.percentiles().0, Some([0.002, 0.040, 0.040]));
        assert_eq!(w.percentiles().text(), "2000 / 40000 / 40000");
        assert_eq!(Window::new(4).percentiles().0, None);
    }
}
