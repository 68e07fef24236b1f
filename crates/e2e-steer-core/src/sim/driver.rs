//! The safety driver: a model of the human who watches the car and takes
//! over (the on-car protocol), and the operator who (re-)engages.
//!
//! While the car is autonomous (PACMod steering enabled) the driver
//! watches. When |lateral offset| exceeds `takeover_offset_m`, or the car
//! would leave the road within `preview_s` at its current heading error,
//! the driver reacts after `reaction_s`: they grab the wheel with at least
//! `takeover_torque_raw` (the PACMod latches its override and disables; the
//! node must see the intervention on its own, from the reports), then steer
//! back to the expert line with a human-like controller (pure pursuit with
//! a look-ahead, through wheel torque: the simulated PACMod turns the wheel
//! at a rate proportional to the torque while disabled).
//!
//! While the car is not autonomous for whatever reason (their own takeover,
//! a node disengage, a fault, a scripted torque), the driver steers. Once
//! `reengage_delay_s` has passed since autonomy ended and the car is back
//! near the line (|offset| <= `settle_offset_m`, |heading error| <=
//! `settle_heading_rad`), they let go of the wheel and the operator asks
//! the node to engage through its normal engage path; if the node is not
//! engaged `retry_s` later, they take the wheel again and retry.
//!
//! Sans-IO: [`SafetyDriver::step`] takes what the driver sees and the time
//! and returns the torque to apply and whether to send an engage request.

use serde::{Deserialize, Serialize};

/// The driver's parameters (the scenario's `driver:`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriverParams {
    /// Take over beyond this |offset| from the expert line, m.
    pub takeover_offset_m: f64,
    /// Also take over if the car would reach the road edge within this
    /// time at its heading error (0: never), s.
    pub preview_s: f64,
    /// From noticing to acting, s.
    pub reaction_s: f64,
    /// From the end of autonomy to the engage request, at least, s.
    pub reengage_delay_s: f64,
    /// Re-engage only this close to the line, m / rad.
    pub settle_offset_m: f64,
    pub settle_heading_rad: f64,
    /// Torque of the grab (must exceed the PACMod's override threshold).
    pub takeover_torque_raw: f64,
    /// Manual steering: torque per rad of steering-wheel error, and its limit.
    pub torque_per_rad: f64,
    pub max_torque_raw: f64,
    /// Pure-pursuit look-ahead of the human: `lookahead_min_m + lookahead_s * v`.
    pub lookahead_min_m: f64,
    pub lookahead_s: f64,
    /// Hands off the wheel this long before pressing engage, s.
    pub release_s: f64,
    /// A failed engage is retried after this, s.
    pub retry_s: f64,
}

impl Default for DriverParams {
    fn default() -> Self {
        Self {
            takeover_offset_m: 1.0,
            preview_s: 0.0,
            reaction_s: 0.3,
            reengage_delay_s: 3.0,
            settle_offset_m: 0.3,
            settle_heading_rad: 0.05,
            takeover_torque_raw: 4.0,
            torque_per_rad: 4.0,
            max_torque_raw: 8.0,
            lookahead_min_m: 6.0,
            lookahead_s: 0.8,
            release_s: 0.3,
            retry_s: 1.5,
        }
    }
}

/// What the driver sees at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriverView {
    /// PACMod steering enabled (the car is autonomous).
    pub autonomous: bool,
    /// Offset from the expert line, m (left +), and heading error, rad.
    pub offset_m: f64,
    pub heading_err_rad: f64,
    pub speed_m_s: f64,
    /// The steering-wheel angle now, rad.
    pub wheel_rad: f64,
    /// The wheel angle the human wants to steer (their controller, e.g.
    /// [`super::oracle::pure_pursuit_wheel`] with their look-ahead), rad.
    pub wanted_wheel_rad: f64,
    /// Distance from the expert line to the road edge on the side the car
    /// is on, m.
    pub edge_m: f64,
}

/// Why the driver took over.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TakeoverReason {
    /// |offset| over the takeover threshold.
    Offset,
    /// About to leave the road.
    LeavingRoad,
}

/// What the driver does at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DriverAction {
    /// Torque on the wheel (STEERING_AUX_RPT raw units), 0 = hands off.
    pub torque_raw: f64,
    /// Ask the node to engage now.
    pub engage: bool,
    /// Set when the driver decides to take over (at the grab).
    pub takeover: Option<TakeoverReason>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Watching,
    Reacting {
        since_ns: u64,
        reason: TakeoverReason,
    },
    /// Grabbing (autonomous still) or steering by hand; the engage may be
    /// asked for from `engage_after_ns` on.
    Manual {
        grabbed: bool,
        engage_after_ns: u64,
    },
    /// Hands off the wheel since `since_ns`, before pressing engage.
    Releasing {
        since_ns: u64,
    },
    /// Engage requested at `at_ns`.
    Engaging {
        at_ns: u64,
    },
}

/// The safety driver (see the module documentation).
#[derive(Clone, Debug)]
pub struct SafetyDriver {
    p: DriverParams,
    phase: Phase,
    takeovers: u64,
}

fn s_ns(s: f64) -> u64 {
    (s.max(0.0) * 1e9).round() as u64
}

impl SafetyDriver {
    /// A driver who starts with the car in manual mode and asks for the
    /// first engage after `reengage_delay_s` (near the line).
    pub fn new(p: DriverParams) -> Self {
        Self::with_first_engage(p, s_ns(p.reengage_delay_s))
    }

    /// ... or first at `first_engage_ns` (the hands come off the wheel
    /// then; the request follows `release_s` later).
    pub fn with_first_engage(p: DriverParams, first_engage_ns: u64) -> Self {
        Self {
            p,
            phase: Phase::Manual {
                grabbed: false,
                engage_after_ns: first_engage_ns,
            },
            takeovers: 0,
        }
    }

    pub fn params(&self) -> &DriverParams {
        &self.p
    }
    pub fn takeovers(&self) -> u64 {
        self.takeovers
    }

    fn manual_torque(&self, v: &DriverView) -> f64 {
        let m = self.p.max_torque_raw;
        (self.p.torque_per_rad * (v.wanted_wheel_rad - v.wheel_rad)).clamp(-m, m)
    }

    fn manual(&mut self, now_ns: u64, grabbed: bool) {
        self.phase = Phase::Manual {
            grabbed,
            engage_after_ns: now_ns + s_ns(self.p.reengage_delay_s),
        };
    }

    /// One step at `now_ns`.
    pub fn step(&mut self, v: &DriverView, now_ns: u64) -> DriverAction {
        let p = self.p;
        let mut act = DriverAction::default();
        match self.phase {
            Phase::Watching => {
                if !v.autonomous {
                    // the node or the PACMod disengaged: drive by hand
                    self.manual(now_ns, false);
                    act.torque_raw = self.manual_torque(v);
                } else if let Some(reason) = self.trigger(v) {
                    self.phase = Phase::Reacting {
                        since_ns: now_ns,
                        reason,
                    };
                }
            }
            Phase::Reacting { since_ns, reason } => {
                if !v.autonomous {
                    self.manual(now_ns, false);
                    act.torque_raw = self.manual_torque(v);
                } else if now_ns >= since_ns + s_ns(p.reaction_s) {
                    self.takeovers += 1;
                    act.takeover = Some(reason);
                    act.torque_raw = self.grab_torque(v);
                    self.manual(now_ns, true);
                }
            }
            Phase::Manual {
                grabbed,
                engage_after_ns,
            } => {
                if v.autonomous && grabbed {
                    // still enabled: keep the grab until the PACMod lets go
                    act.torque_raw = self.grab_torque(v);
                } else if v.autonomous {
                    // engaged by someone else: watch
                    self.phase = Phase::Watching;
                } else {
                    let settled = v.offset_m.abs() <= p.settle_offset_m
                        && v.heading_err_rad.abs() <= p.settle_heading_rad;
                    if now_ns >= engage_after_ns && settled {
                        self.phase = Phase::Releasing { since_ns: now_ns };
                    } else {
                        act.torque_raw = self.manual_torque(v);
                    }
                }
            }
            Phase::Releasing { since_ns } => {
                if v.autonomous {
                    self.phase = Phase::Watching;
                } else if now_ns >= since_ns + s_ns(p.release_s) {
                    act.engage = true;
                    self.phase = Phase::Engaging { at_ns: now_ns };
                }
            }
            Phase::Engaging { at_ns } => {
                if v.autonomous {
                    self.phase = Phase::Watching;
                } else if now_ns >= at_ns + s_ns(p.retry_s) {
                    // not engaged: take the wheel again, retry soon
                    self.phase = Phase::Manual {
                        grabbed: false,
                        engage_after_ns: now_ns,
                    };
                    act.torque_raw = self.manual_torque(v);
                }
            }
        }
        act
    }

    /// Whether the driver would take over now.
    fn trigger(&self, v: &DriverView) -> Option<TakeoverReason> {
        if v.offset_m.abs() > self.p.takeover_offset_m {
            return Some(TakeoverReason::Offset);
        }
        if self.p.preview_s > 0.0 {
            let ahead = v.offset_m + v.speed_m_s * v.heading_err_rad.sin() * self.p.preview_s;
            if ahead.abs() > v.edge_m {
                return Some(TakeoverReason::LeavingRoad);
            }
        }
        None
    }

    /// The grab: at least the takeover torque, in the direction back to the line.
    fn grab_torque(&self, v: &DriverView) -> f64 {
        let t = self.manual_torque(v);
        let dir = if t != 0.0 {
            t.signum()
        } else if v.offset_m > 0.0 {
            -1.0
        } else {
            1.0
        };
        dir * t.abs().max(self.p.takeover_torque_raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    fn view(autonomous: bool, offset_m: f64) -> DriverView {
        DriverView {
            autonomous,
            offset_m,
            heading_err_rad: 0.0,
            speed_m_s: 8.0,
            wheel_rad: 0.0,
            wanted_wheel_rad: -0.5 * offset_m.signum(),
            edge_m: 2.0,
        }
    }

    #[test]
    fn takes_over_after_the_reaction_time_and_reengages_after_the_delay() {
        let mut d = SafetyDriver::new(DriverParams::default());
        // starts manual, near the line: lets go after the delay, then engages
        assert!(!d.step(&view(false, 0.0), 0).engage);
        let a = d.step(&view(false, 0.0), 3 * S);
        assert!(!a.engage && a.torque_raw == 0.0);
        assert!(!d.step(&view(false, 0.0), 3 * S + S / 10).engage);
        assert!(d.step(&view(false, 0.0), 3 * S + 3 * S / 10).engage);
        assert_eq!(d.step(&view(true, 0.0), 3 * S + S / 2).torque_raw, 0.0);
        // drifts out: nothing for the reaction time, then the grab
        let t0 = 10 * S;
        assert_eq!(d.step(&view(true, 1.2), t0), DriverAction::default());
        assert_eq!(d.step(&view(true, 1.3), t0 + S / 5).torque_raw, 0.0);
        let a = d.step(&view(true, 1.3), t0 + 3 * S / 10);
        assert_eq!(a.takeover, Some(TakeoverReason::Offset));
        assert!(a.torque_raw <= -4.0, "{a:?}");
        assert_eq!(d.takeovers(), 1);
        // the PACMod disables; the driver steers, lets go 3 s after the grab
        let a = d.step(&view(false, 0.8), t0 + S / 2);
        assert!(a.torque_raw < 0.0 && !a.engage);
        assert!(d.step(&view(false, 0.1), t0 + 3 * S).torque_raw != 0.0);
        assert_eq!(d.step(&view(false, 0.1), t0 + 33 * S / 10).torque_raw, 0.0);
        assert!(d.step(&view(false, 0.1), t0 + 36 * S / 10).engage);
        // the node did not engage: take the wheel, then retry
        assert!(!d.step(&view(false, 0.1), t0 + 4 * S).engage);
        let a = d.step(&view(false, 0.1), t0 + 51 * S / 10);
        assert!(!a.engage);
        d.step(&view(false, 0.1), t0 + 52 * S / 10);
        assert!(d.step(&view(false, 0.1), t0 + 55 * S / 10).engage);
    }
}
