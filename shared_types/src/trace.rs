//! Per-message timing: each stage stamps CLOCK_MONOTONIC nanoseconds on receive and publish, so
//! the sim can close the loop and attribute latency to stages and hops.

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

/// Where in the control loop a stamp was taken. The discriminant indexes [`Trace::stamps_ns`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Stamp {
    SimPublish = 0,
    PerceptionReceive = 1,
    PerceptionPublish = 2,
    IpcReceive = 3,
    IpcPublish = 4,
    PlannerReceive = 5,
    PlannerPublish = 6,
    SimReceive = 7,
}

impl Stamp {
    pub const COUNT: usize = 8;
    pub const ALL: [Stamp; Stamp::COUNT] = [
        Stamp::SimPublish,
        Stamp::PerceptionReceive,
        Stamp::PerceptionPublish,
        Stamp::IpcReceive,
        Stamp::IpcPublish,
        Stamp::PlannerReceive,
        Stamp::PlannerPublish,
        Stamp::SimReceive,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Stamp::SimPublish => "sim_publish",
            Stamp::PerceptionReceive => "perception_receive",
            Stamp::PerceptionPublish => "perception_publish",
            Stamp::IpcReceive => "ipc_receive",
            Stamp::IpcPublish => "ipc_publish",
            Stamp::PlannerReceive => "planner_receive",
            Stamp::PlannerPublish => "planner_publish",
            Stamp::SimReceive => "sim_receive",
        }
    }
}

/// Carried by every message: the control step, the trial and the stamps written so far
/// (0 = not yet stamped). Downstream stages copy the trace of the message they consumed.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::Trace")]
pub struct Trace {
    pub seq: u64,
    pub trial: u64,
    pub stamps_ns: [u64; Stamp::COUNT],
}

impl Trace {
    pub fn new(seq: u64, trial: u64) -> Self {
        Self { seq, trial, stamps_ns: [0; Stamp::COUNT] }
    }

    /// Records the current monotonic time for `stamp`.
    pub fn stamp(&mut self, stamp: Stamp) {
        self.stamps_ns[stamp as usize] = monotonic_ns();
    }

    pub fn get(&self, stamp: Stamp) -> Option<u64> {
        match self.stamps_ns[stamp as usize] {
            0 => None,
            t => Some(t),
        }
    }

    /// Nanoseconds from `from` to `to`, if both were stamped and in order.
    pub fn span_ns(&self, from: Stamp, to: Stamp) -> Option<u64> {
        let (a, b) = (self.get(from)?, self.get(to)?);
        b.checked_sub(a)
    }
}

/// CLOCK_MONOTONIC in nanoseconds: comparable across processes on one host, unlike `Instant`.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_need_both_stamps_in_order() {
        let mut t = Trace::new(3, 1);
        assert_eq!(t.span_ns(Stamp::SimPublish, Stamp::SimReceive), None);
        t.stamps_ns[Stamp::SimPublish as usize] = 100;
        t.stamps_ns[Stamp::SimReceive as usize] = 350;
        assert_eq!(t.span_ns(Stamp::SimPublish, Stamp::SimReceive), Some(250));
        assert_eq!(t.span_ns(Stamp::SimReceive, Stamp::SimPublish), None);
    }

    #[test]
    fn monotonic_clock_advances() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0 && b >= a);
    }
}
