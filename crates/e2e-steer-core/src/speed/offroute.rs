//! What to do when the vehicle leaves the expert route (sans-IO).
//!
//! Each lookup result is fed in with [`OffRoute::on_lookup`]; each control
//! tick asks [`OffRoute::tick`] for the raw target. On the route the raw
//! target is the clipped expert speed. When matches stop being accepted (or
//! poses stop arriving for `pose_timeout`), the last on-route target is held
//! for `hold`; then the raw target ramps down to zero at `ramp_decel`. Once
//! the ramp is at zero and the car is at a standstill (or `stop_timeout`
//! after the ramp ended) the machine reports [`OffRouteAction::Disengage`]
//! with the cause, once, and stays latched until [`OffRoute::reset`].
//! An accepted match during the hold or the ramp returns to tracking.

/// Parameters (see [`super::params::OffRouteParams`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffRouteLimits {
    pub hold_ns: u64,
    pub ramp_decel_m_s2: f64,
    pub pose_timeout_ns: u64,
    pub standstill_m_s: f64,
    pub stop_timeout_ns: u64,
}

/// Why the route was lost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LostReason {
    /// The nearest expert point was farther than the acceptance distance.
    TooFar {
        distance_m: f64,
        max_distance_m: f64,
    },
    /// No pose for longer than the pose timeout.
    PoseTimeout { age_ns: u64 },
    /// No pose was ever received.
    NoPose,
}

impl std::fmt::Display for LostReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooFar {
                distance_m,
                max_distance_m,
            } => write!(
                f,
                "nearest expert point {distance_m:.1} m away (accepted up to {max_distance_m:.1} m)"
            ),
            Self::PoseTimeout { age_ns } => {
                write!(f, "no pose for {:.2} s", *age_ns as f64 * 1e-9)
            }
            Self::NoPose => write!(f, "no pose received"),
        }
    }
}

/// Phase of the off-route machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RoutePhase {
    /// Waiting for the first accepted match.
    Acquiring,
    /// Following the expert.
    OnRoute,
    /// Route lost at `since_ns`; holding the last target.
    Holding { since_ns: u64, reason: LostReason },
    /// Ramping the target down; started at `since_ns` from `from_m_s`.
    RampingDown {
        since_ns: u64,
        from_m_s: f64,
        reason: LostReason,
    },
    /// Disengage reported; latched.
    Stopped { reason: LostReason },
}

/// The result of a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffRouteOutput {
    /// Raw (unshaped) target speed.
    pub raw_target_m_s: f64,
    pub phase: RoutePhase,
    pub action: Option<OffRouteAction>,
}

/// An action for the caller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OffRouteAction {
    /// Stop autonomous driving: the route was lost and the car is stopped.
    Disengage { cause: LostReason },
}

/// The off-route state machine.
#[derive(Clone, Debug)]
pub struct OffRoute {
    limits: OffRouteLimits,
    phase: RoutePhase,
    last_target_m_s: f64,
    last_pose_ns: Option<u64>,
    /// First tick since construction or reset (grace for the first pose).
    first_tick_ns: Option<u64>,
}

impl OffRoute {
    pub fn new(limits: OffRouteLimits) -> Self {
        Self {
            limits,
            phase: RoutePhase::Acquiring,
            last_target_m_s: 0.0,
            last_pose_ns: None,
            first_tick_ns: None,
        }
    }

    /// Back to `Acquiring` (e.g. on re-engagement).
    pub fn reset(&mut self) {
        self.phase = RoutePhase::Acquiring;
        self.last_target_m_s = 0.0;
        self.first_tick_ns = None;
    }

    pub fn phase(&self) -> RoutePhase {
        self.phase
    }

    /// A lookup result at `now_ns`: `Ok(clipped target)` if the match was
    /// accepted, `Err(reason)` if not.
    pub fn on_lookup(&mut self, result: Result<f64, LostReason>, now_ns: u64) {
        self.last_pose_ns = Some(now_ns);
        match result {
            Ok(target_m_s) => {
                if !matches!(self.phase, RoutePhase::Stopped { .. }) {
                    self.phase = RoutePhase::OnRoute;
                    self.last_target_m_s = target_m_s;
                }
            }
            Err(reason) => self.lose(reason, now_ns),
        }
    }

    fn lose(&mut self, reason: LostReason, now_ns: u64) {
        if matches!(self.phase, RoutePhase::OnRoute) {
            self.phase = RoutePhase::Holding {
                since_ns: now_ns,
                reason,
            };
        } else if matches!(self.phase, RoutePhase::Acquiring) {
            // Never on the route: nothing to hold, go straight to the ramp.
            self.phase = RoutePhase::RampingDown {
                since_ns: now_ns,
                from_m_s: 0.0,
                reason,
            };
        }
    }

    /// The raw target at `now_ns`, with the measured speed for the
    /// standstill check.
    pub fn tick(&mut self, now_ns: u64, measured_speed_m_s: f64) -> OffRouteOutput {
        let l = self.limits;
        match self.last_pose_ns {
            Some(t) if now_ns.saturating_sub(t) > l.pose_timeout_ns => {
                let age_ns = now_ns.saturating_sub(t);
                self.lose(LostReason::PoseTimeout { age_ns }, now_ns);
            }
            None => {
                let first = *self.first_tick_ns.get_or_insert(now_ns);
                if now_ns.saturating_sub(first) > l.pose_timeout_ns {
                    self.lose(LostReason::NoPose, now_ns);
                }
            }
            _ => {}
        }
        if let RoutePhase::Holding { since_ns, reason } = self.phase {
            if now_ns.saturating_sub(since_ns) >= l.hold_ns {
                self.phase = RoutePhase::RampingDown {
                    since_ns: now_ns,
                    from_m_s: self.last_target_m_s,
                    reason,
                };
            }
        }
        let mut action = None;
        let raw = match self.phase {
            RoutePhase::Acquiring => 0.0,
            RoutePhase::OnRoute | RoutePhase::Holding { .. } => self.last_target_m_s,
            RoutePhase::RampingDown {
                since_ns,
                from_m_s,
                reason,
            } => {
                let elapsed_s = now_ns.saturating_sub(since_ns) as f64 * 1e-9;
                let v = (from_m_s - l.ramp_decel_m_s2 * elapsed_s).max(0.0);
                if v <= 0.0 {
                    let ramp_end_ns =
                        since_ns + (from_m_s / l.ramp_decel_m_s2.max(1e-9) * 1e9).min(1e18) as u64;
                    let stopped = measured_speed_m_s.abs() <= l.standstill_m_s;
                    let timed_out = now_ns.saturating_sub(ramp_end_ns) >= l.stop_timeout_ns;
                    if stopped || timed_out {
                        self.phase = RoutePhase::Stopped { reason };
                        action = Some(OffRouteAction::Disengage { cause: reason });
                    }
                }
                v
            }
            RoutePhase::Stopped { .. } => 0.0,
        };
        OffRouteOutput {
            raw_target_m_s: raw,
            phase: self.phase,
            action,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn limits() -> OffRouteLimits {
        OffRouteLimits {
            hold_ns: 2_000 * MS,
            ramp_decel_m_s2: 1.0,
            pose_timeout_ns: 500 * MS,
            standstill_m_s: 0.2,
            stop_timeout_ns: 5_000 * MS,
        }
    }

    #[test]
    fn holds_then_ramps_then_disengages_once() {
        let mut m = OffRoute::new(limits());
        m.on_lookup(Ok(8.0), 0);
        assert_eq!(m.tick(0, 8.0).raw_target_m_s, 8.0);
        let far = LostReason::TooFar {
            distance_m: 40.0,
            max_distance_m: 10.0,
        };
        let mut t = 0;
        let mut disengaged_at = None;
        while t < 20_000 * MS {
            t += 33 * MS;
            m.on_lookup(Err(far), t);
            let out = m.tick(t, if t < 11_000 * MS { 5.0 } else { 0.0 });
            if t < 2_000 * MS {
                assert_eq!(out.raw_target_m_s, 8.0, "hold at {t}");
            }
            if t > 2_100 * MS && t < 9_900 * MS {
                assert!(out.raw_target_m_s < 8.0 && out.raw_target_m_s > 0.0);
            }
            if let Some(OffRouteAction::Disengage { cause }) = out.action {
                assert!(disengaged_at.is_none(), "disengage reported twice");
                assert_eq!(cause, far);
                disengaged_at = Some(t);
            }
        }
        // Ramp 8 m/s at 1 m/s^2 ends at ~10 s; the car reports 0 at 11 s.
        let at = disengaged_at.expect("never disengaged");
        assert!((11_000 * MS..11_100 * MS).contains(&at), "{at}");
        // Latched: an accepted match does not resume.
        m.on_lookup(Ok(8.0), t + MS);
        assert!(matches!(
            m.tick(t + MS, 0.0).phase,
            RoutePhase::Stopped { .. }
        ));
        m.reset();
        m.on_lookup(Ok(8.0), t + 2 * MS);
        assert_eq!(m.tick(t + 2 * MS, 0.0).raw_target_m_s, 8.0);
    }

    /// The pose timeout (and the no-pose timeout from the first tick) is
    /// lost one nanosecond after it has fully elapsed, never at it.
    #[test]
    fn pose_timeouts_trip_just_after_they_elapse() {
        let mut m = OffRoute::new(limits());
        m.on_lookup(Ok(6.0), 100 * MS);
        assert_eq!(m.tick(600 * MS, 6.0).phase, RoutePhase::OnRoute);
        assert!(matches!(
            m.tick(600 * MS + 1, 6.0).phase,
            RoutePhase::Holding {
                reason: LostReason::PoseTimeout { age_ns },
                ..
            } if age_ns == 500 * MS + 1
        ));
        let mut m = OffRoute::new(limits());
        // (moving, so that the ramp from 0 is not at once a standstill)
        assert_eq!(m.tick(50 * MS, 5.0).phase, RoutePhase::Acquiring);
        assert_eq!(m.tick(550 * MS, 5.0).phase, RoutePhase::Acquiring);
        assert!(matches!(
            m.tick(550 * MS + 1, 5.0).phase,
            RoutePhase::RampingDown {
                reason: LostReason::NoPose,
                ..
            }
        ));
    }

    /// A car that never comes to a standstill is disengaged the stop
    /// timeout after the ramp's end (8 m/s at 2 m/s^2: 4 s after the 2 s
    /// hold), not at the standstill.
    #[test]
    fn a_car_that_does_not_stop_is_disengaged_after_the_stop_timeout() {
        let mut m = OffRoute::new(OffRouteLimits {
            ramp_decel_m_s2: 2.0,
            ..limits()
        });
        m.on_lookup(Ok(8.0), 0);
        let far = LostReason::TooFar {
            distance_m: 40.0,
            max_distance_m: 10.0,
        };
        let mut t = 0;
        let mut disengaged_at = None;
        while t < 20_000 * MS && disengaged_at.is_none() {
            t += 10 * MS;
            m.on_lookup(Err(far), t);
            if let Some(OffRouteAction::Disengage { .. }) = m.tick(t, 3.0).action {
                disengaged_at = Some(t);
            }
        }
        // hold until 2.01 s, ramp to 0 by 6.01 s, stop timeout 5 s
        let at = disengaged_at.expect("never disengaged");
        assert!((11_000 * MS..11_050 * MS).contains(&at), "{at}");
    }

    #[test]
    fn lost_reasons_read_as_sentences() {
        let far = LostReason::TooFar {
            distance_m: 12.34,
            max_distance_m: 10.0,
        };
        assert_eq!(
            far.to_string(),
            "nearest expert point 12.3 m away (accepted up to 10.0 m)"
        );
        let t = LostReason::PoseTimeout { age_ns: 1_250 * MS };
        assert_eq!(t.to_string(), "no pose for 1.25 s");
        assert_eq!(LostReason::NoPose.to_string(), "no pose received");
    }

    #[test]
    fn reacquiring_during_hold_resumes_and_pose_timeout_loses_route() {
        let mut m = OffRoute::new(limits());
        m.on_lookup(Ok(6.0), 0);
        let far = LostReason::TooFar {
            distance_m: 12.0,
            max_distance_m: 10.0,
        };
        m.on_lookup(Err(far), 100 * MS);
        assert!(matches!(
            m.tick(100 * MS, 6.0).phase,
            RoutePhase::Holding { .. }
        ));
        m.on_lookup(Ok(7.0), 200 * MS);
        assert_eq!(m.tick(200 * MS, 6.0).phase, RoutePhase::OnRoute);
        // Poses stop: after 0.5 s the route is lost by timeout.
        let out = m.tick(800 * MS, 6.0);
        assert!(
            matches!(
                out.phase,
                RoutePhase::Holding {
                    reason: LostReason::PoseTimeout { .. },
                    ..
                }
            ),
            "{:?}",
            out.phase
        );
        // Never a pose at all: ramp (from 0) and disengage on standstill.
        let mut m = OffRoute::new(limits());
        assert_eq!(m.tick(0, 0.0).action, None);
        assert_eq!(m.tick(400 * MS, 0.0).action, None);
        let out = m.tick(600 * MS, 0.0);
        assert_eq!(
            out.action,
            Some(OffRouteAction::Disengage {
                cause: LostReason::NoPose
            })
        );
    }

    #[test]
    fn ramp_that_never_stops_the_car_disengages_after_stop_timeout() {
        let mut m = OffRoute::new(limits());
        m.on_lookup(Ok(2.0), 0);
        let far = LostReason::TooFar {
            distance_m: 50.0,
            max_distance_m: 10.0,
        };
        let mut t = 0;
        let mut at = None;
        while t < 20_000 * MS && at.is_none() {
            t += 10 * MS;
            m.on_lookup(Err(far), t);
            if m.tick(t, 3.0).action.is_some() {
                at = Some(t);
            }
        }
        // Lost at 10 ms; hold 2 s + ramp 2 s + stop timeout 5 s.
        assert_eq!(at, Some(9_010 * MS));
    }
}
