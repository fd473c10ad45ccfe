//! Wall-clock stamps of tick deadlines: a tick's deadline is a
//! CLOCK_MONOTONIC instant; its stamp is the same instant on CLOCK_REALTIME,
//! mapped with one offset measured when the loop starts.
//!
//! One offset, not a fresh `clock_gettime(CLOCK_REALTIME)` per tick: the two
//! clocks advance at the same (NTP-slewed) rate, so the mapping does not
//! drift, and a tick's stamp is its deadline, not the moment it happened to
//! run (no lag from wake-up latency or skipped periods). A step of the wall
//! clock during the run (settimeofday, an NTP step) is not followed: stamps
//! stay on the time line of the start.

use crate::clock;

/// CLOCK_MONOTONIC → CLOCK_REALTIME by a fixed offset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeMap {
    offset_ns: i64,
}

impl RealtimeMap {
    /// Measures the offset now: of a few (monotonic, realtime, monotonic)
    /// readings, the one with the shortest gap, realtime minus the
    /// midpoint of its two monotonic readings (error ≤ half that gap,
    /// typically tens of ns).
    pub fn measure() -> RealtimeMap {
        let mut best = (u64::MAX, 0i64);
        for _ in 0..5 {
            let a = clock::now_ns();
            let r = clock::realtime_ns();
            let b = clock::now_ns();
            let gap = b.saturating_sub(a);
            if gap < best.0 {
                let mid = a + gap / 2;
                best = (gap, r as i64 - mid as i64);
            }
        }
        RealtimeMap { offset_ns: best.1 }
    }

    /// A map with this offset (realtime − monotonic, ns).
    pub fn from_offset(offset_ns: i64) -> RealtimeMap {
        RealtimeMap { offset_ns }
    }

    /// Realtime minus monotonic, ns.
    pub fn offset_ns(&self) -> i64 {
        self.offset_ns
    }

    /// The CLOCK_REALTIME time (ns since the Unix epoch, 0 before it) of the
    /// CLOCK_MONOTONIC instant `mono_ns`. Wait-free, no system call.
    #[inline]
    pub fn realtime_ns(&self, mono_ns: u64) -> u64 {
        (mono_ns as i64).saturating_add(self.offset_ns).max(0) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_monotonic_instants_onto_the_wall_clock() {
        let m = RealtimeMap::measure();
        let (a, r, b) = (clock::now_ns(), clock::realtime_ns(), clock::now_ns());
        // The realtime reading lies between the two mapped monotonic ones
        // (with 1 ms of slack for a preempted measurement).
        assert!(m.realtime_ns(a) <= r + 1_000_000, "{m:?} {a} {r}");
        assert!(r <= m.realtime_ns(b) + 1_000_000, "{m:?} {b} {r}");
        // Fixed offset: instants map 1:1, so periods keep their length.
        assert_eq!(m.realtime_ns(a + 1_000) - m.realtime_ns(a), 1_000);
    }

    #[test]
    fn real_time_ticks_are_stamped_with_their_deadlines() {
        use crate::testing::servo_with_float;
        use crate::{ChannelConfig, Executive, OverrunPolicy, RigBuilder, SchedConfig, TickBuf};
        let rig = RigBuilder::new(1e-3)
            .channel(ChannelConfig::default(), servo_with_float(1e-3, 60.0))
            .build()
            .unwrap();
        let (sink, mut rx) = crate::output_ring(64, 1, 1);
        let mut sched = SchedConfig::new(1_000_000);
        sched.overrun = OverrunPolicy::Skip;
        let before = clock::realtime_ns();
        let report = Executive::new(rig, sched)
            .output(sink)
            .max_ticks(50)
            .run(&std::sync::atomic::AtomicBool::new(false))
            .unwrap();
        let after = clock::realtime_ns();
        let mut buf = TickBuf::new(1);
        let mut stamps = Vec::new();
        while rx.pop_tick(&mut buf) {
            stamps.push(buf.timing().stamp_ns);
        }
        assert_eq!(stamps.len(), 50);
        // On the period grid (a skipped period leaves a gap of whole
        // periods, never a stamp off the grid), inside the run.
        let skipped: u64 = stamps
            .windows(2)
            .map(|w| {
                let d = w[1] - w[0];
                assert_eq!(d % 1_000_000, 0, "{stamps:?}");
                d / 1_000_000 - 1
            })
            .sum();
        // Periods skipped after the last tick (its own overrun, on a
        // loaded machine) are counted but leave no gap between stamps.
        assert!(
            skipped <= report.skipped_periods,
            "{skipped} > {} {stamps:?}",
            report.skipped_periods
        );
        assert!(
            before < stamps[0] && stamps[49] < after + 1_000_000,
            "{before} {stamps:?} {after}"
        );
    }

    #[test]
    fn saturates_before_the_epoch() {
        assert_eq!(RealtimeMap::from_offset(-10).realtime_ns(5), 0);
        assert_eq!(RealtimeMap::from_offset(10).realtime_ns(5), 15);
    }
}
