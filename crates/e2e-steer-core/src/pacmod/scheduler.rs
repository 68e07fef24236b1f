//! Command scheduler (sans-IO): which command frame is due when.
//!
//! Every command in use is re-sent every `period` whatever the model's rate
//! (the PACMod treats commands as a watchdog); two frames are never closer
//! than `spacing`. A slot keeps its phase (due += period) unless it fell
//! more than a period behind. [`CommandScheduler::urgent`] makes every slot
//! due now (used when engagement drops, so ENABLE=0 goes out at once);
//! [`CommandScheduler::due_now`] makes one slot due now and first in line
//! (a fresh steering setpoint does not queue behind the other commands).
//!
//! **Clearing the way for an expected setpoint.** A periodic frame sent just
//! before a fresh setpoint arrives would hold it back by up to `spacing`.
//! [`CommandScheduler::expect`] says when the next fresh setpoint is
//! expected (the node core knows: a camera frame the inference loop will
//! take has arrived, plus the fastest and the slowest recent latency).
//! Periodic frames that fall due from `spacing + margin` before the
//! earliest instant to `margin` after the latest are then sent *early*,
//! right away, if they are off the bus by the earliest instant, and their
//! period restarts from that send. No frame is ever sent later than without
//! it, so the watchdog rate holds.
//!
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
    /// Half-width of the cleared window around an expected setpoint; 0: off.
    clear_margin_ns: u64,
    /// From `expect`: slots due in `[start, end)` may go out from `from`.
    clear: Option<Clear>,
}

#[derive(Clone, Copy, Debug)]
struct Clear {
    from: u64,
    /// The earliest instant the setpoint may come.
    earliest: u64,
    start: u64,
    end: u64,
}

impl CommandScheduler {
    pub fn new(period_ns: u64, spacing_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            spacing_ns,
            slots: [Slot::default(); 5],
            last_tx_ns: None,
            first: None,
            clear_margin_ns: 0,
            clear: None,
        }
    }

    /// Turns on [`Self::expect`], with the cleared window reaching
    /// `margin_ns` past either end of the expected span (0: off).
    pub fn with_clear_margin(mut self, margin_ns: u64) -> Self {
        self.clear_margin_ns = margin_ns;
        self
    }

    /// A fresh setpoint for `slot` is expected from `earliest_ns` to
    /// `latest_ns` (told at `now_ns`): periodic frames due around then go
    /// out early, from now, so that it finds the bus free (see the module
    /// doc). However late `latest_ns`, no slot goes early by more than a
    /// period: each is due at most a period after its last send. Replaced
    /// by the next call; ended by [`Self::due_now`] and [`Self::urgent`].
    pub fn expect(&mut self, slot: CommandSlot, earliest_ns: u64, latest_ns: u64, now_ns: u64) {
        if self.clear_margin_ns == 0 || !self.slots[slot as usize].in_use {
            return;
        }
        let reach = self.spacing_ns.saturating_add(self.clear_margin_ns);
        self.clear = Some(Clear {
            from: now_ns,
            earliest: earliest_ns,
            start: earliest_ns.saturating_sub(reach),
            end: latest_ns
                .max(earliest_ns)
                .saturating_add(self.clear_margin_ns),
        });
    }

    /// When slot `i` may go out: its due time, or earlier if it falls in
    /// the cleared window and can still be off the bus (one spacing) by the
    /// earliest instant the setpoint may come.
    fn send_time_ns(&self, i: usize) -> u64 {
        let due = self.slots[i].next_due_ns;
        match self.clear {
            Some(c) if due >= c.start && due < c.end => {
                let t = c.from.max(self.earliest_allowed_ns());
                if t < due && t.saturating_add(self.spacing_ns) <= c.earliest {
                    t
                } else {
                    due
                }
            }
            _ => due,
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

    /// Makes every slot in use due now (and ends the cleared window).
    pub fn urgent(&mut self, now_ns: u64) {
        self.clear = None;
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
            self.clear = None;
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
        let first = self.first.take();
        let in_use = |i: usize| self.slots[i].in_use;
        let is_due = |i: usize| in_use(i) && self.slots[i].next_due_ns <= now_ns;
        let may_go = |i: usize| in_use(i) && self.send_time_ns(i) <= now_ns;
        let first = first.filter(|&i| is_due(i));
        // Else the slot due earliest (ties: slot order), early ones last.
        let i = first.or_else(|| {
            (0..self.slots.len())
                .filter(|&i| may_go(i))
                .min_by_key(|&i| self.slots[i].next_due_ns)
        })?;
        // Early: the period restarts from now. Else the slot keeps its
        // phase, unless it fell a period behind.
        let due = self.slots[i].next_due_ns.min(now_ns);
        let mut next = due.saturating_add(self.period_ns);
        if next <= now_ns {
            next = now_ns.saturating_add(self.period_ns);
        }
        self.slots[i].next_due_ns = next;
        self.last_tx_ns = Some(now_ns);
        Some(CommandSlot::ALL[i])
    }

    /// When the next frame may go out (respecting the spacing); `u64::MAX`
    /// if no slot is in use.
    pub fn next_deadline_ns(&self) -> u64 {
        (0..self.slots.len())
            .filter(|&i| self.slots[i].in_use)
            .map(|i| self.send_time_ns(i).max(self.earliest_allowed_ns()))
            .min()
            .unwrap_or(u64::MAX)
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

    /// Deactivating another slot leaves a fresh setpoint first in line.
    #[test]
    fn a_fresh_setpoint_stays_first_when_another_slot_stops() {
        let mut s = CommandScheduler::new(33 * MS, MS);
        s.activate(CommandSlot::Accel, 0);
        s.activate(CommandSlot::Brake, 0);
        s.activate(CommandSlot::Steering, 10 * MS);
        // at 20 ms accel (due 0) is the most overdue; the fresh steering
        // setpoint still goes ahead of it
        s.due_now(CommandSlot::Steering, 20 * MS);
        s.deactivate(CommandSlot::Brake);
        assert!(s.in_use(CommandSlot::Steering) && s.in_use(CommandSlot::Accel));
        assert!(!s.in_use(CommandSlot::Brake));
        assert_eq!(s.poll(20 * MS), Some(CommandSlot::Steering));
        assert_eq!(s.poll(21 * MS), Some(CommandSlot::Accel));
        assert_eq!(s.poll(22 * MS), None, "brake is not in use");
    }

    /// How a simulated camera frame's setpoint comes: the latency is
    /// 6.0 .. 8.0 ms, or 10.0 .. 12.0 ms for every `slow_every`-th taken
    /// frame (0: never); the scheduler is told it comes 6 ms after the
    /// frame at the earliest and `latest_ns` after it at the latest, and
    /// told so when the frame arrives, or 2.5 ms later for every
    /// `told_late_every`-th frame (0: never; the control loop did not get
    /// the CPU at once).
    #[derive(Clone, Copy)]
    struct Latency {
        slow_every: u64,
        latest_ns: u64,
        told_late_every: u64,
    }

    const STEADY: Latency = Latency {
        slow_every: 0,
        latest_ns: 8 * MS,
        told_late_every: 0,
    };

    /// Steering, accel and brake re-sent every 33 ms. Camera frames every
    /// `camera_ns`, every `take_every`-th taken; each taken frame's fresh
    /// setpoint arrives as `lat` says, and is expected as it says
    /// (`expect`, told when the frame arrives). 60 s, polled every 10 us.
    /// Returns how long each fresh setpoint waited and every slot's sends.
    fn run_frames(
        margin_ns: u64,
        camera_ns: u64,
        take_every: u64,
        lat: Latency,
    ) -> (Vec<u64>, [Vec<u64>; 3]) {
        let mut s = CommandScheduler::new(33 * MS, MS).with_clear_margin(margin_ns);
        for slot in [
            CommandSlot::Steering,
            CommandSlot::Accel,
            CommandSlot::Brake,
        ] {
            s.activate(slot, 0);
        }
        let (mut waits, mut sent) = (Vec::new(), [Vec::new(), Vec::new(), Vec::new()]);
        let (mut frame, mut next_frame_ns, mut fresh_at) = (0u64, 5 * MS, None);
        let (mut pending, mut tell) = (None, None);
        let mut last_tx: Option<u64> = None;
        let mut t = 0;
        while t < 60_000 * MS {
            if t >= next_frame_ns {
                if frame % take_every == 0 {
                    let taken = frame / take_every;
                    let late = lat.told_late_every > 0 && taken % lat.told_late_every == 1;
                    tell = Some((t, if late { t + 2_500_000 } else { t }));
                    let slow = lat.slow_every > 0 && taken * 7 % lat.slow_every == 3;
                    let base = if slow { 10 * MS } else { 6 * MS };
                    fresh_at = Some(t + base + (frame * 7919 % 201) * 10_000);
                }
                frame += 1;
                next_frame_ns += camera_ns;
            }
            if let Some((recv, at)) = tell.filter(|&(_, at)| t >= at) {
                s.expect(
                    CommandSlot::Steering,
                    recv + 6 * MS,
                    recv + lat.latest_ns,
                    at,
                );
                tell = None;
            }
            if fresh_at.is_some_and(|f| t >= f) {
                s.due_now(CommandSlot::Steering, t);
                pending = Some(t);
                fresh_at = None;
            }
            if let Some(slot) = s.poll(t) {
                if let Some(prev) = last_tx {
                    assert!(t - prev >= MS, "spacing at {t}");
                }
                last_tx = Some(t);
                sent[slot as usize].push(t);
                if slot == CommandSlot::Steering {
                    if let Some(p) = pending.take() {
                        waits.push(t - p);
                    }
                }
            } else if t >= last_tx.unwrap_or(0) + MS {
                assert!(s.next_deadline_ns() > t, "deadline in the past at {t}");
            }
            t += 10_000;
        }
        (waits, sent)
    }

    fn max_gap(times: &[u64]) -> u64 {
        times.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0)
    }

    fn waited(waits: &[u64]) -> usize {
        waits.iter().filter(|&&w| w > 0).count()
    }

    /// No periodic frame goes out later than it would without clearing: at
    /// most a period plus the spacing behind the other two.
    fn assert_rate_holds(sent: &[Vec<u64>; 3], what: &str) {
        for (slot, times) in sent.iter().enumerate() {
            let gap = max_gap(times);
            assert!(gap <= 33 * MS + 2 * MS, "{what} slot {slot}: gap {gap}");
            assert!(
                times.len() >= 1800,
                "{what} slot {slot}: {} sends",
                times.len()
            );
        }
    }

    /// With the window cleared, no fresh setpoint waits for a periodic
    /// frame, and the re-send rate holds.
    #[test]
    fn expected_setpoints_find_the_bus_free() {
        for (camera_ns, take_every) in [(33_333_333, 1), (33_333_333, 2), (100 * MS, 1)] {
            let what = format!("{camera_ns} / {take_every}");
            let (waits, sent) = run_frames(3 * MS, camera_ns, take_every, STEADY);
            assert_eq!(waited(&waits), 0, "{what}");
            assert_rate_holds(&sent, &what);
            // Without it, some do wait.
            let (waits, _) = run_frames(0, camera_ns, take_every, STEADY);
            assert!(
                waited(&waits) > 20,
                "{what}: only {} waited",
                waited(&waits)
            );
        }
    }

    /// Slow frames (one in 8 takes 10-12 ms instead of 6-8) find the bus
    /// free too when the window reaches their latest instant; a window
    /// that ends with the usual latencies leaves some of them waiting.
    #[test]
    fn slow_setpoints_find_the_bus_free_when_the_window_reaches_them() {
        let mut short_window_waits = 0;
        for (camera_ns, take_every) in [(33_333_333, 1), (33_333_333, 2), (100 * MS, 1)] {
            let what = format!("{camera_ns} / {take_every}");
            let reaching = Latency {
                slow_every: 8,
                latest_ns: 12 * MS,
                told_late_every: 0,
            };
            let (waits, sent) = run_frames(3 * MS, camera_ns, take_every, reaching);
            assert_eq!(waited(&waits), 0, "{what}");
            assert_rate_holds(&sent, &what);
            let usual_only = Latency {
                latest_ns: 8 * MS,
                ..reaching
            };
            let (waits, _) = run_frames(3 * MS, camera_ns, take_every, usual_only);
            short_window_waits += waited(&waits);
        }
        // (7 at 30 Hz, 2 at 15 Hz, none at 10 Hz)
        assert!(short_window_waits > 5, "only {short_window_waits} waited");
    }

    /// Told 2.5 ms after the frame arrived (every third frame), the window
    /// has begun, but a periodic frame sent then is still off the bus long
    /// before the setpoint comes: it goes early, and no setpoint waits.
    #[test]
    fn setpoints_told_late_still_find_the_bus_free() {
        for (camera_ns, take_every) in [(33_333_333, 1), (33_333_333, 2), (100 * MS, 1)] {
            let what = format!("{camera_ns} / {take_every}");
            let late = Latency {
                told_late_every: 3,
                ..STEADY
            };
            let (waits, sent) = run_frames(3 * MS, camera_ns, take_every, late);
            assert_eq!(waited(&waits), 0, "{what}");
            assert_rate_holds(&sent, &what);
        }
    }

    #[test]
    fn an_early_frame_restarts_its_period_and_urgent_ends_the_window() {
        let mut s = CommandScheduler::new(33 * MS, MS).with_clear_margin(3 * MS);
        s.activate(CommandSlot::Steering, 0);
        s.activate(CommandSlot::Accel, 0);
        assert_eq!(s.poll(0), Some(CommandSlot::Steering));
        assert_eq!(s.poll(MS), Some(CommandSlot::Accel));
        // Both due at 33 and 34 ms; a setpoint expected at 36 ms, told at
        // 28 ms: the window is 32..39 ms, so both go out early.
        s.expect(CommandSlot::Steering, 36 * MS, 36 * MS, 28 * MS);
        assert_eq!(s.next_deadline_ns(), 28 * MS);
        assert_eq!(s.poll(28 * MS), Some(CommandSlot::Steering));
        assert_eq!(s.poll(29 * MS), Some(CommandSlot::Accel));
        assert_eq!(s.poll(30 * MS), None);
        s.due_now(CommandSlot::Steering, 36 * MS);
        assert_eq!(s.poll(36 * MS), Some(CommandSlot::Steering));
        // Accel's period restarted at 29 ms.
        assert_eq!(s.next_deadline_ns(), 62 * MS);
        // Told too late for Accel to be off the bus by the earliest
        // instant: it goes when due.
        let earliest = 62 * MS + MS / 2;
        s.expect(
            CommandSlot::Steering,
            earliest,
            64 * MS,
            61 * MS + MS * 6 / 10,
        );
        assert_eq!(s.next_deadline_ns(), 62 * MS);
        // Told in time, though inside the window (from 58.5 ms): early.
        s.expect(CommandSlot::Steering, earliest, 64 * MS, 61 * MS);
        assert_eq!(s.next_deadline_ns(), 61 * MS);
        // urgent() ends the window and makes everything due.
        s.expect(CommandSlot::Steering, 100 * MS, 100 * MS, 63 * MS);
        s.urgent(63 * MS);
        assert_eq!(s.poll(63 * MS), Some(CommandSlot::Accel));
        assert_eq!(s.poll(64 * MS), Some(CommandSlot::Steering));
    }

    #[test]
    fn slew_limits_and_clamps() {
        assert_eq!(slew(0.0, 10.0, 3.0, 0.033, 8.0), 3.0 * 0.033);
        assert_eq!(slew(7.99, 10.0, 3.0, 0.033, 8.0), 8.0);
        assert_eq!(slew(0.0, f64::NAN, 3.0, 0.033, 8.0), 0.0);
        assert_eq!(slew(9.0, 0.0, 3.0, 0.0, 8.0), 8.0);
    }
}
