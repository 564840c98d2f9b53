//! Link pacing: a serial line carries at most `baud / 10` bytes per second (8N1: a start
//! bit, eight data bits, a stop bit). The [`Pacer`] is the sans-IO bookkeeping, the async
//! runner sleeps until the times it gives.

/// Bits on the wire per byte at 8N1.
pub const BITS_PER_BYTE: f64 = 10.0;

/// Schedules bytes on one direction of a serial line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pacer {
    byte_time_s: f64,
    free_at_s: f64,
}

impl Pacer {
    /// A line at `baud` bits per second.
    pub fn new(baud: u32) -> Self {
        Self {
            byte_time_s: BITS_PER_BYTE / f64::from(baud.max(1)),
            free_at_s: f64::NEG_INFINITY,
        }
    }

    /// Seconds one byte occupies the line.
    pub fn byte_time_s(&self) -> f64 {
        self.byte_time_s
    }

    /// Queues `n` bytes handed over at `now_s`; returns when the last of them has left the
    /// line (the earliest time the far end can have them all). Bytes queue behind earlier
    /// ones that are still being sent.
    pub fn schedule(&mut self, now_s: f64, n: usize) -> f64 {
        let start = self.free_at_s.max(now_s);
        self.free_at_s = start + n as f64 * self.byte_time_s;
        self.free_at_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_queue_at_the_line_rate() {
        let mut p = Pacer::new(115_200);
        // A 79-byte GET_VALUES reply takes 6.86 ms at 115200 baud.
        let done = p.schedule(1.0, 79);
        assert!((done - 1.0 - 79.0 * 10.0 / 115_200.0).abs() < 1e-12);
        // Handed over before the line is free: it waits.
        let next = p.schedule(1.001, 10);
        assert!((next - done - 10.0 * 10.0 / 115_200.0).abs() < 1e-12);
        // After an idle gap, it starts at once.
        assert!((p.schedule(5.0, 1) - 5.0 - 10.0 / 115_200.0).abs() < 1e-12);
    }
}
