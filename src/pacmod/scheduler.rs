//! Command scheduler (sans-IO): which command frame is due when.
//!
//! Every command in use is re-sent every `period` whatever the model's rate
//! (the PACMod treats commands as a watchdog); two frames are never closer
//! than `spacing`. A slot keeps its phase (due += period) unless it fell
//! more than a period behind. [`CommandScheduler::urgent`] makes every slot
//! due now (used when engagement drops, so ENABLE=0 goes out at once);
//! [`CommandScheduler::due_now`] makes one slot due now and first in line
//! (a fresh steering setpoint does not queue behind the other commands).
//! [`slew`] is the position limiter applied to STEERING_CMD.

/// The commands the node may send, in send order within a cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CommandSlot {
    Steering = 0,
    Accel = 1,
    Brake = 2,
    Shift = 3,
    Turn = 4,
}

impl CommandSlot {
    pub const ALL: [CommandSlot; 5] = [
        CommandSlot::Steering,
        CommandSlot::Accel,
        CommandSlot::Brake,
        CommandSlot::Shift,
        CommandSlot::Turn,
    ];
}

#[derive(Clone, Copy, Debug, Default)]
struct Slot {
    in_use: bool,
    next_due_ns: u64,
}

#[derive(Clone, Debug)]
pub struct CommandScheduler {
    period_ns: u64,
    spacing_ns: u64,
    slots: [Slot; 5],
    last_tx_ns: Option<u64>,
    /// Set by `due_now`: this slot goes out before any other due slot.
    first: Option<usize>,
}

impl CommandScheduler {
    pub fn new(period_ns: u64, spacing_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            spacing_ns,
            slots: [Slot::default(); 5],
            last_tx_ns: None,
            first: None,
        }
    }

    /// Starts re-sending `slot` (first frame due now); no-op if in use.
    pub fn activate(&mut self, slot: CommandSlot, now_ns: u64) {
        let s = &mut self.slots[slot as usize];
        if !s.in_use {
            *s = Slot {
                in_use: true,
                next_due_ns: now_ns,
            };
        }
    }

    pub fn deactivate(&mut self, slot: CommandSlot) {
        self.slots[slot as usize].in_use = false;
        if self.first == Some(slot as usize) {
            self.first = None;
        }
    }

    pub fn in_use(&self, slot: CommandSlot) -> bool {
        self.slots[slot as usize].in_use
    }

    /// Makes every slot in use due now.
    pub fn urgent(&mut self, now_ns: u64) {
        for s in self.slots.iter_mut().filter(|s| s.in_use) {
            s.next_due_ns = s.next_due_ns.min(now_ns);
        }
    }

    /// Makes one slot due now and first in line (a fresh setpoint goes out
    /// at once, ahead of other due slots, instead of waiting for the next
    /// cycle; the spacing rule still holds).
    pub fn due_now(&mut self, slot: CommandSlot, now_ns: u64) {
        let s = &mut self.slots[slot as usize];
        if s.in_use {
            s.next_due_ns = s.next_due_ns.min(now_ns);
            self.first = Some(slot as usize);
        }
    }

    fn earliest_allowed_ns(&self) -> u64 {
        self.last_tx_ns
            .map_or(0, |t| t.saturating_add(self.spacing_ns))
    }

    /// The slot whose frame is due now (and marks it sent), if any.
    pub fn poll(&mut self, now_ns: u64) -> Option<CommandSlot> {
        if now_ns < self.earliest_allowed_ns() {
            return None;
        }
        let slots = &self.slots;
        let is_due = |i: usize| slots[i].in_use && slots[i].next_due_ns <= now_ns;
        let first = self.first.take().filter(|&i| is_due(i));
        // Else the slot due earliest (ties: slot order).
        let i = first.or_else(|| {
            (0..slots.len())
                .filter(|&i| is_due(i))
                .min_by_key(|&i| slots[i].next_due_ns)
        })?;
        let due = slots[i].next_due_ns;
        let mut next = due.saturating_add(self.period_ns);
        if next <= now_ns {
            next = now_ns.saturating_add(self.period_ns);
        }
        self.slots[i].next_due_ns = next;
        self.last_tx_ns = Some(now_ns);
        Some(CommandSlot::ALL[i])
    }

    /// When the next frame is due (respecting the spacing); `u64::MAX` if
    /// no slot is in use.
    pub fn next_deadline_ns(&self) -> u64 {
        let due = self
            .slots
            .iter()
            .filter(|s| s.in_use)
            .map(|s| s.next_due_ns)
            .min()
            .unwrap_or(u64::MAX);
        if due == u64::MAX {
            due
        } else {
            due.max(self.earliest_allowed_ns())
        }
    }
}

/// One step of the position limiter: moves `current` towards `target` by at
/// most `rate_rad_s * dt_s`, and keeps the result within `+-max_rad`.
pub fn slew(current_rad: f64, target_rad: f64, rate_rad_s: f64, dt_s: f64, max_rad: f64) -> f64 {
    let max = if max_rad.is_finite() {
        max_rad.abs()
    } else {
        0.0
    };
    let cur = if current_rad.is_finite() {
        current_rad.clamp(-max, max)
    } else {
        0.0
    };
    if !target_rad.is_finite() {
        return cur;
    }
    let target = target_rad.clamp(-max, max);
    let step_max = (rate_rad_s * dt_s).abs();
    let step_max = if step_max.is_finite() { step_max } else { 0.0 };
    (cur + (target - cur).clamp(-step_max, step_max)).clamp(-max, max)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn resends_every_period_with_spacing() {
        let mut s = CommandScheduler::new(33 * MS, MS);
        s.activate(CommandSlot::Steering, 0);
        s.activate(CommandSlot::Accel, 0);
        s.activate(CommandSlot::Brake, 0);
        assert_eq!(s.poll(0), Some(CommandSlot::Steering));
        assert_eq!(s.poll(0), None, "spacing");
        assert_eq!(s.next_deadline_ns(), MS);
        assert_eq!(s.poll(MS), Some(CommandSlot::Accel));
        assert_eq!(s.poll(2 * MS), Some(CommandSlot::Brake));
        assert_eq!(s.poll(3 * MS), None);
        assert_eq!(s.next_deadline_ns(), 33 * MS);
        assert_eq!(s.poll(33 * MS), Some(CommandSlot::Steering));
        s.urgent(40 * MS);
        assert_eq!(s.poll(40 * MS), Some(CommandSlot::Accel));
        assert_eq!(s.poll(41 * MS), Some(CommandSlot::Brake));
        assert_eq!(s.poll(41 * MS + MS / 2), None);
    }

    #[test]
    fn a_fresh_setpoint_goes_ahead_of_other_due_slots() {
        let mut s = CommandScheduler::new(33 * MS, MS);
        for slot in [
            CommandSlot::Steering,
            CommandSlot::Accel,
            CommandSlot::Brake,
        ] {
            s.activate(slot, 0);
        }
        assert_eq!(s.poll(0), Some(CommandSlot::Steering), "ties: slot order");
        assert_eq!(s.poll(MS), Some(CommandSlot::Accel));
        assert_eq!(s.poll(2 * MS), Some(CommandSlot::Brake));
        // At 34.5 ms steering (due 33) and accel (due 34) are late; a fresh
        // steering setpoint at 34.5 goes ahead of accel, and at 35.2 ms one
        // waits for the spacing, then still goes first.
        let t = 34 * MS + MS / 2;
        s.due_now(CommandSlot::Steering, t);
        assert_eq!(s.poll(t), Some(CommandSlot::Steering));
        s.due_now(CommandSlot::Steering, t + MS * 7 / 10);
        assert_eq!(s.poll(t + MS * 7 / 10), None, "spacing still holds");
        assert_eq!(s.poll(t + MS), Some(CommandSlot::Steering));
        assert_eq!(s.poll(t + 2 * MS), Some(CommandSlot::Accel));
        assert_eq!(s.poll(t + 3 * MS), Some(CommandSlot::Brake));
        // Accel and brake keep their phase (both due at 66 ms); steering is
        // re-sent one period after the fresh setpoint's due time.
        assert_eq!(s.poll(66 * MS), Some(CommandSlot::Accel));
        assert_eq!(s.poll(67 * MS), Some(CommandSlot::Brake));
        assert_eq!(s.next_deadline_ns(), t + MS * 7 / 10 + 33 * MS);
        // A deactivated slot loses its place in line.
        let t2 = 100 * MS;
        s.due_now(CommandSlot::Steering, t2);
        s.deactivate(CommandSlot::Steering);
        assert_eq!(s.poll(t2), Some(CommandSlot::Accel));
    }

    #[test]
    fn slew_limits_and_clamps() {
        assert_eq!(slew(0.0, 10.0, 3.0, 0.033, 8.0), 3.0 * 0.033);
        assert_eq!(slew(7.99, 10.0, 3.0, 0.033, 8.0), 8.0);
        assert_eq!(slew(0.0, f64::NAN, 3.0, 0.033, 8.0), 0.0);
        assert_eq!(slew(9.0, 0.0, 3.0, 0.0, 8.0), 8.0);
    }
}
