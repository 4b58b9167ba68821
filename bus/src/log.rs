//! Warnings about refused input without a flood of them: a hostile sender can make a role
//! refuse thousands of messages a second, so a role logs the first refusal and then at most
//! one line per period, saying how many it refused in between. The counts by kind are in
//! every role's metrics either way.

use std::fmt::Display;
use std::time::{Duration, Instant};

/// One rate-limited warning stream.
#[derive(Debug)]
pub struct RefusalLog {
    what: &'static str,
    period: Duration,
    last: Option<Instant>,
    suppressed: u64,
}

impl RefusalLog {
    /// Refusals of `what` (e.g. "a transitions message"), at most one line per second.
    pub fn new(what: &'static str) -> Self {
        Self {
            what,
            period: Duration::from_secs(1),
            last: None,
            suppressed: 0,
        }
    }

    /// Logs this refusal, or counts it for the next line; returns whether it logged.
    pub fn refused(&mut self, from: &str, why: &dyn Display) -> bool {
        self.refused_at(Instant::now(), from, why)
    }

    fn refused_at(&mut self, now: Instant, from: &str, why: &dyn Display) -> bool {
        if self.last.is_some_and(|last| now < last + self.period) {
            self.suppressed += 1;
            return false;
        }
        let more = std::mem::take(&mut self.suppressed);
        if more == 0 {
            tracing::warn!(%from, "refused {}: {why}", self.what);
        } else {
            tracing::warn!(%from, "refused {}: {why} ({more} more refused since the last line)", self.what);
        }
        self.last = Some(now);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_of_refusals_logs_one_line_per_period() {
        let mut log = RefusalLog::new("a test message");
        let start = Instant::now();
        let logged: usize = (0..10_000)
            .map(|i| {
                // 10k refusals over 2.5 s: one line at the start and one per second after.
                let at = start + Duration::from_micros(250 * i);
                usize::from(log.refused_at(at, "k", &"garbage"))
            })
            .sum();
        // Lines at refusals 0 (0 s), 4000 (1 s) and 8000 (2 s); the 1999 after the last wait.
        assert_eq!(logged, 3);
        assert_eq!(log.suppressed, 1999);
    }
}
