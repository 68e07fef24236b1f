//! The speed core: pose -> lookup -> off-route machine -> target shaping ->
//! longitudinal controller -> pedal ratios (sans-IO, time is an input).
//!
//! The node feeds it poses ([`SpeedCore::on_pose`]) and VEHICLE_SPEED_RPT
//! values ([`SpeedCore::on_speed_report`]) as they arrive and calls
//! [`SpeedCore::tick`] on each 30 Hz command slot with whether the PACMod
//! layer is engaged; the returned pedal ratios go into ACCEL_CMD / BRAKE_CMD
//! and a returned disengage cause goes to the engagement state machine. On
//! disengage ACCEL_CMD / BRAKE_CMD go out with ENABLE=0 and pedal 0: the
//! PACMod releases the pedals to the driver (it does not hold the brake).

use super::controller::{LongitudinalController, PedalCommand};
use super::lookup::{DirectionalLookup, LookupError, LookupMatch};
use super::offroute::{LostReason, OffRoute, OffRouteAction, RoutePhase};
use super::params::SpeedParams;
use super::target::{ShapedTarget, TargetShaper};
use super::trajectory::Trajectory;
use crate::param::{ParamError, Within};

/// Why the speed core asks to disengage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SpeedDisengageCause {
    /// The route was lost; the target ramped to a stop.
    OffRoute(LostReason),
    /// VEHICLE_SPEED_RPT missing, invalid or older than the timeout.
    SpeedReportStale { age_ns: Option<u64> },
}

impl std::fmt::Display for SpeedDisengageCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::OffRoute(r) => write!(f, "off the expert route: {r}"),
            Self::SpeedReportStale { age_ns: Some(a) } => {
                write!(
                    f,
                    "no valid VEHICLE_SPEED_RPT for {:.2} s",
                    *a as f64 * 1e-9
                )
            }
            Self::SpeedReportStale { age_ns: None } => write!(f, "no valid VEHICLE_SPEED_RPT yet"),
        }
    }
}

/// Everything one tick decides.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedOutput {
    /// Pedal ratios for ACCEL_CMD / BRAKE_CMD (both zero when disengaged).
    pub pedals: PedalCommand,
    /// The shaped target the controller tracked.
    pub target: ShapedTarget,
    /// The raw target before shaping (clipped expert, held or ramped).
    pub raw_target_m_s: f64,
    pub phase: RoutePhase,
    /// Set once when the core wants autonomous driving to stop.
    pub disengage: Option<SpeedDisengageCause>,
}

/// Errors building the core.
#[derive(Debug, thiserror::Error)]
pub enum SpeedCoreError {
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error(transparent)]
    Lookup(#[from] LookupError),
}

/// See the module documentation.
pub struct SpeedCore {
    params: SpeedParams,
    lookup: DirectionalLookup,
    off_route: OffRoute,
    shaper: TargetShaper,
    controller: LongitudinalController,
    last_speed: Option<(u64, f64)>,
    last_match: Option<LookupMatch>,
    engaged: bool,
    stale_reported: bool,
}

impl SpeedCore {
    pub fn new(params: SpeedParams, trajectory: &Trajectory) -> Result<Self, SpeedCoreError> {
        params.validate().within("speed")?;
        let lookup = DirectionalLookup::new(trajectory, params.lookup.lookahead_m.get())?;
        Ok(Self {
            off_route: OffRoute::new(params.off_route_limits()),
            shaper: TargetShaper::new(params.target_limits()),
            controller: LongitudinalController::new(params.controller),
            lookup,
            params,
            last_speed: None,
            last_match: None,
            engaged: false,
            stale_reported: false,
        })
    }

    /// A pose in the map frame. Returns the accepted match, if any.
    pub fn on_pose(
        &mut self,
        x_m: f64,
        y_m: f64,
        yaw_rad: f64,
        now_ns: u64,
    ) -> Option<LookupMatch> {
        let max = self.params.lookup.max_match_distance_m.get();
        let result = self.lookup.lookup(x_m, y_m, yaw_rad, max);
        let limits = self.shaper.limits();
        let fed = match result {
            Ok(m) => Ok(limits.clipped(m.expert_speed_m_s)),
            Err(near) => Err(LostReason::TooFar {
                distance_m: near.map_or(f64::INFINITY, |m| m.distance_m),
                max_distance_m: max,
            }),
        };
        self.off_route.on_lookup(fed, now_ns);
        self.last_match = result.ok();
        self.last_match
    }

    /// A VEHICLE_SPEED_RPT: speed and its VALID bit.
    pub fn on_speed_report(&mut self, speed_m_s: f64, valid: bool, now_ns: u64) {
        if valid && speed_m_s.is_finite() {
            self.last_speed = Some((now_ns, speed_m_s));
        }
    }

    /// The last accepted match.
    pub fn last_match(&self) -> Option<LookupMatch> {
        self.last_match
    }

    /// One command slot at `now_ns`; `engaged` is the PACMod layer's state.
    pub fn tick(&mut self, now_ns: u64, engaged: bool) -> SpeedOutput {
        let timeout = self.params.speed_report_timeout_ns();
        let speed = match self.last_speed {
            Some((t, v)) if now_ns.saturating_sub(t) <= timeout => Ok(v),
            Some((t, _)) => Err(Some(now_ns.saturating_sub(t))),
            None => Err(None),
        };
        let measured = speed.unwrap_or(f64::NAN);
        if engaged && !self.engaged {
            // Engagement edge: start the target where the car is.
            self.shaper.reset(speed.unwrap_or(0.0));
            self.controller.reset();
            if matches!(self.off_route.phase(), RoutePhase::Stopped { .. }) {
                self.off_route.reset();
                if let Some(m) = self.last_match {
                    let clipped = self.shaper.limits().clipped(m.expert_speed_m_s);
                    self.off_route.on_lookup(Ok(clipped), now_ns);
                }
            }
            self.stale_reported = false;
        }
        self.engaged = engaged;
        let route = self.off_route.tick(now_ns, speed.unwrap_or(0.0));
        if !engaged {
            self.shaper.reset(speed.unwrap_or(0.0));
            self.controller.reset();
            return SpeedOutput {
                pedals: PedalCommand::default(),
                target: self.shaper.current(),
                raw_target_m_s: route.raw_target_m_s,
                phase: route.phase,
                disengage: None,
            };
        }
        let target = self.shaper.update(route.raw_target_m_s, now_ns);
        let pedals = self.controller.update(target, measured, now_ns);
        let mut disengage = route
            .action
            .map(|OffRouteAction::Disengage { cause }| SpeedDisengageCause::OffRoute(cause));
        if let Err(age_ns) = speed {
            if !self.stale_reported {
                self.stale_reported = true;
                disengage = Some(SpeedDisengageCause::SpeedReportStale { age_ns });
            }
        } else {
            self.stale_reported = false;
        }
        SpeedOutput {
            pedals,
            target,
            raw_target_m_s: route.raw_target_m_s,
            phase: route.phase,
            disengage,
        }
    }
}
