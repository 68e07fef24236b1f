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
//! **Quiet window.** The fresh setpoints come at the camera's cadence, which
//! is not the re-send period (30 Hz camera, 33 ms period). A periodic frame
//! sent just before a fresh setpoint arrives would hold it back by up to
//! `spacing`. So with a quiet margin set ([`CommandScheduler::with_quiet_margin`],
//! `pacmod.quiet_margin_us`), from the second fresh setpoint on, the
//! scheduler expects the next one one cadence later (a running mean of the
//! intervals) and sends no periodic frame from `spacing + margin` before
//! that instant to `margin` after it. A periodic frame that falls due inside
//! goes out just after the fresh frame or when the window ends: at most
//! `spacing + 2 * margin` late (7 ms with the defaults), plus the spacing
//! behind the other commands. [`CommandScheduler::urgent`] cancels the window.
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
    /// The last fresh setpoint (`due_now`) and the running mean interval.
    fresh_ns: Option<u64>,
    cadence_ns: Option<u64>,
    /// No periodic frame goes out in `[start, end)` (see the module doc).
    quiet: Option<(u64, u64)>,
    /// How far on either side of the expected fresh setpoint the window
    /// reaches (its arrival jitters with decode and inference time); 0: off.
    quiet_margin_ns: u64,
}

impl CommandScheduler {
    pub fn new(period_ns: u64, spacing_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            spacing_ns,
            slots: [Slot::default(); 5],
            last_tx_ns: None,
            first: None,
            fresh_ns: None,
            cadence_ns: None,
            quiet: None,
            quiet_margin_ns: 0,
        }
    }

    /// Turns the quiet window on (`margin_ns` > 0; see the module doc).
    pub fn with_quiet_margin(mut self, margin_ns: u64) -> Self {
        self.quiet_margin_ns = margin_ns;
        self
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

    /// Makes every slot in use due now (and cancels the quiet window).
    pub fn urgent(&mut self, now_ns: u64) {
        self.quiet = None;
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
            self.expect_next_fresh(now_ns);
        }
    }

    /// Updates the cadence of fresh setpoints and the next quiet window.
    fn expect_next_fresh(&mut self, now_ns: u64) {
        if self.quiet_margin_ns == 0 {
            return;
        }
        let margin = self.quiet_margin_ns;
        let reach = self.spacing_ns + margin;
        let dt = self.fresh_ns.map(|t| now_ns.saturating_sub(t));
        self.fresh_ns = Some(now_ns);
        // A cadence shorter than the window, or longer than 4 periods (a
        // stall, a dropped frame) is not one to plan around.
        let plausible = |dt: u64| dt > 2 * reach && dt <= 4 * self.period_ns;
        self.cadence_ns = match (dt.filter(|&d| plausible(d)), self.cadence_ns) {
            (Some(d), Some(c)) if d.abs_diff(c) < c / 4 => Some((7 * c + d) / 8),
            (Some(d), _) => Some(d),
            (None, _) => None,
        };
        self.quiet = self.cadence_ns.map(|c| {
            let expected = now_ns.saturating_add(c);
            (expected - reach, expected.saturating_add(margin))
        });
    }

    /// Whether `now_ns` is inside the quiet window.
    fn is_quiet(&self, now_ns: u64) -> bool {
        self.quiet
            .is_some_and(|(start, end)| now_ns >= start && now_ns < end)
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
        if first.is_none() && self.is_quiet(now_ns) {
            return None;
        }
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
            return due;
        }
        let at = due.max(self.earliest_allowed_ns());
        match self.quiet {
            Some((start, end)) if self.first.is_none() && at >= start && at < end => end,
            _ => at,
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

    /// Steering, accel and brake re-sent every 33 ms; fresh steering
    /// setpoints at the camera's 33.33 ms with +-1 ms of jitter, for 60 s,
    /// polled every 10 us. Returns how long each fresh setpoint waited and
    /// the send times of every slot.
    const MARGIN: u64 = 3 * MS;

    fn run_cadence(camera_period_ns: u64, jitter_ns: u64, secs: u64) -> (Vec<u64>, [Vec<u64>; 3]) {
        let mut s = CommandScheduler::new(33 * MS, MS).with_quiet_margin(MARGIN);
        let slots = [
            CommandSlot::Steering,
            CommandSlot::Accel,
            CommandSlot::Brake,
        ];
        for slot in slots {
            s.activate(slot, 0);
        }
        let (mut waits, mut sent) = (Vec::new(), [Vec::new(), Vec::new(), Vec::new()]);
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut frame_ns = 5 * MS;
        let mut fresh_at = frame_ns;
        let mut pending = None;
        let mut last_tx: Option<u64> = None;
        let mut t = 0;
        while t < secs * 1000 * MS {
            if t >= fresh_at {
                s.due_now(CommandSlot::Steering, t);
                pending = Some(t);
                frame_ns += camera_period_ns;
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                fresh_at = frame_ns + seed % (2 * jitter_ns + 1);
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
            } else {
                assert!(s.next_deadline_ns() > t || t < last_tx.unwrap_or(0) + MS);
            }
            t += 10_000;
        }
        (waits, sent)
    }

    fn max_gap(times: &[u64]) -> u64 {
        times.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0)
    }

    /// The quiet window: once the cadence is known, no fresh setpoint waits
    /// for a periodic frame, and no command goes more than the window late.
    #[test]
    fn fresh_setpoints_at_the_camera_cadence_never_wait() {
        let (waits, sent) = run_cadence(33_333_333, MS, 60);
        assert_eq!(waits.len(), 1800);
        let waited: Vec<_> = waits[2..].iter().filter(|&&w| w > 0).collect();
        assert!(
            waited.is_empty(),
            "{} of 1798 waited: {waited:?}",
            waited.len()
        );
        let late_bound = 33 * MS + MS + 2 * MARGIN;
        for (slot, times) in sent.iter().enumerate() {
            assert!(
                max_gap(times) <= late_bound,
                "slot {slot}: {}",
                max_gap(times)
            );
            // The watchdog rate holds on average: 60 s / 33 ms.
            assert!(times.len() >= 1800, "slot {slot}: {}", times.len());
        }
        // Without the window (a cadence the scheduler cannot plan around:
        // jitter wider than the window), fresh setpoints do wait.
        let (waits, _) = run_cadence(33_333_333, 4 * MS, 60);
        assert!(waits.iter().filter(|&&w| w > 0).count() > 50);
    }

    /// At 12 Hz (a cadence of 2.5 periods) the window works the same way,
    /// and when the setpoints stop the periodic re-sends carry on.
    #[test]
    fn slower_cadence_and_stopped_setpoints() {
        let (waits, sent) = run_cadence(83_333_333, MS, 20);
        assert!(waits[2..].iter().all(|&w| w == 0));
        for (slot, times) in sent.iter().enumerate() {
            let gap = max_gap(times);
            assert!(gap <= 33 * MS + MS + 2 * MARGIN, "slot {slot}: {gap}");
        }
        let mut s = CommandScheduler::new(33 * MS, MS).with_quiet_margin(MARGIN);
        s.activate(CommandSlot::Steering, 0);
        s.activate(CommandSlot::Accel, 0);
        let drain = |s: &mut CommandScheduler, from: u64, to: u64| {
            let mut sent = Vec::new();
            for t in (from..to).step_by(10_000) {
                if let Some(slot) = s.poll(t) {
                    sent.push((t / 10_000, slot));
                }
            }
            sent
        };
        use CommandSlot::{Accel, Steering};
        let mut log = Vec::new();
        for t in [0, 33_333_333, 66_666_666] {
            s.due_now(Steering, t);
            log.extend(drain(&mut s, t, t + 33 * MS / 10));
        }
        // In units of 10 us: accel keeps its 33 ms phase behind the fresh
        // setpoints.
        let want = [(0, Steering), (100, Accel), (3333, Steering)];
        assert_eq!(log[..3], want);
        assert_eq!(log[3..], [(3433, Accel), (6666, Steering), (6766, Accel)]);
        // The next is expected at 100 ms: quiet from 96 to 103 ms. The
        // periodic steering and accel (both due at 99 ms) wait for the
        // window's end.
        assert!(drain(&mut s, 70 * MS, 103 * MS).is_empty());
        assert_eq!(
            drain(&mut s, 103 * MS, 110 * MS),
            [(10300, Steering), (10400, Accel)]
        );
        // No more setpoints: plain periodic re-sends, each on its phase.
        assert_eq!(
            drain(&mut s, 110 * MS, 140 * MS),
            [(13200, Steering), (13300, Accel)]
        );
    }

    /// `urgent` (ENABLE=0 on disengagement) is never held by the window.
    #[test]
    fn urgent_cancels_the_quiet_window() {
        let mut s = CommandScheduler::new(33 * MS, MS).with_quiet_margin(MARGIN);
        s.activate(CommandSlot::Steering, 0);
        s.activate(CommandSlot::Accel, 0);
        for t in [0, 33 * MS] {
            s.due_now(CommandSlot::Steering, t);
            assert_eq!(s.poll(t), Some(CommandSlot::Steering));
        }
        let _ = s.poll(34 * MS);
        // Quiet from 63 ms to 68 ms; at 64 ms the node disengages.
        assert!(s.poll(64 * MS).is_none());
        s.urgent(64 * MS);
        assert_eq!(s.next_deadline_ns(), 64 * MS);
        assert_eq!(s.poll(64 * MS), Some(CommandSlot::Steering));
        assert_eq!(s.poll(65 * MS), Some(CommandSlot::Accel));
    }

    #[test]
    fn slew_limits_and_clamps() {
        assert_eq!(slew(0.0, 10.0, 3.0, 0.033, 8.0), 3.0 * 0.033);
        assert_eq!(slew(7.99, 10.0, 3.0, 0.033, 8.0), 8.0);
        assert_eq!(slew(0.0, f64::NAN, 3.0, 0.033, 8.0), 0.0);
        assert_eq!(slew(9.0, 0.0, 3.0, 0.0, 8.0), 8.0);
    }
}
