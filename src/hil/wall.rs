//! The ROS (wall) clock of a run against the harness's monotonic clock,
//! across steps of the wall clock (`faults: wall_clock_step`).
//!
//! The camera stamps its frames on the wall clock of the computer it shares
//! with the node; the harness works on its monotonic clock. [`WallOffsets`]
//! keeps every offset (wall - monotonic) that has been in effect, so a stamp
//! the node sends back (a command carries its frame's stamp) maps onto the
//! monotonic clock whichever side of a step it was taken on. `--fast` steps
//! a simulated wall clock; real time steps the real one
//! ([`crate::can::clock::step_realtime`]) and records the new offset.

/// The offsets in effect so far, the latest last.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WallOffsets {
    offsets: Vec<u64>,
}

impl WallOffsets {
    /// A wall clock `offset_ns` ahead of the monotonic one.
    pub fn new(offset_ns: u64) -> Self {
        Self {
            offsets: vec![offset_ns],
        }
    }

    /// The offset in effect now.
    pub fn current(&self) -> u64 {
        self.offsets.last().copied().unwrap_or(0)
    }

    /// The wall clock at monotonic `mono_ns`, with the offset in effect now.
    pub fn wall_ns(&self, mono_ns: u64) -> u64 {
        mono_ns.saturating_add(self.current())
    }

    /// The wall clock stepped by `step_ns` (simulated: nothing else moves).
    pub fn step(&mut self, step_ns: i64) {
        let next = i128::from(self.current()) + i128::from(step_ns);
        self.record(next.clamp(0, i128::from(u64::MAX)) as u64);
    }

    /// The wall clock now stands `offset_ns` ahead (as read after a real
    /// step).
    pub fn record(&mut self, offset_ns: u64) {
        if self.offsets.last() != Some(&offset_ns) {
            self.offsets.push(offset_ns);
        }
    }

    /// How many steps there were.
    pub fn steps(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// A wall-clock stamp back on the monotonic clock, for something stamped
    /// at or before `now_mono_ns`: of the offsets that were in effect, the
    /// one that puts it latest without passing `now_mono_ns` (a step of a
    /// second or more leaves the others far off). With none of them (a
    /// stamp from another clock), the current offset's.
    pub fn mono_ns(&self, stamp_ns: u64, now_mono_ns: u64) -> u64 {
        self.offsets
            .iter()
            .filter_map(|&o| stamp_ns.checked_sub(o))
            .filter(|&t| t <= now_mono_ns)
            .max()
            .unwrap_or_else(|| stamp_ns.saturating_sub(self.current()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: u64 = 3_600_000_000_000;
    const S: u64 = 1_000_000_000;

    #[test]
    fn stamps_map_back_on_either_side_of_a_step_forward_or_back() {
        let epoch = 1_700_000_000 * S;
        for step in [H as i64, -(H as i64), 2 * S as i64] {
            let mut w = WallOffsets::new(epoch);
            // a frame taken at 10 s, before the step at 11 s
            let before = w.wall_ns(10 * S);
            w.step(step);
            assert_eq!(w.steps(), 1);
            assert_eq!(
                w.current() as i128,
                epoch as i128 + i128::from(step),
                "step {step}"
            );
            // one taken at 12 s, after it
            let after = w.wall_ns(12 * S);
            // the node sends both back at 12.5 s
            let now = 12 * S + S / 2;
            assert_eq!(w.mono_ns(before, now), 10 * S, "step {step}");
            assert_eq!(w.mono_ns(after, now), 12 * S, "step {step}");
            // the stamps themselves say the step happened
            assert_eq!(
                after as i128 - before as i128,
                2 * S as i128 + i128::from(step)
            );
        }
    }

    #[test]
    fn no_step_is_the_plain_offset_and_a_foreign_stamp_uses_the_current_one() {
        let mut w = WallOffsets::new(100 * S);
        assert_eq!(w.steps(), 0);
        assert_eq!(w.mono_ns(w.wall_ns(5 * S), 6 * S), 5 * S);
        w.record(100 * S);
        assert_eq!(w.steps(), 0, "the same offset read again is no step");
        // a stamp later than now on every offset, and one before the epoch
        assert_eq!(w.mono_ns(200 * S, 6 * S), 100 * S);
        assert_eq!(w.mono_ns(5 * S, 6 * S), 0);
        // a step back past zero saturates
        w.step(-(1000 * S as i64));
        assert_eq!(w.current(), 0);
    }
}
