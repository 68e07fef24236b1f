//! Intervention detection: the safety driver taking over with force.
//!
//! Sources (each a [`InterventionCause`]): rising edges of GLOBAL_RPT
//! SYSTEM_OVERRIDE_ACTIVE and of the OVERRIDE_ACTIVE bit of STEERING_RPT (and
//! ACCEL_RPT / BRAKE_RPT), a rising edge of STEERING_AUX_RPT
//! USER_INTERACTION, and |RAW_TORQUE| at or above a configured threshold for
//! a configured time (valid samples only). The wheel *moving* is never a
//! source: turning with the model, without force, is not an intervention.
//!
//! The detector tracks edges all the time (so an edge is a real edge) but
//! reports only while `armed` (engaging or engaged).

use super::messages::{GlobalRpt, PedalRpt, SteeringAuxRpt, SteeringRpt};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InterventionCause {
    SystemOverride,
    SteeringOverride,
    AccelOverride,
    BrakeOverride,
    UserInteraction,
    Torque,
}

impl InterventionCause {
    pub const ALL: [InterventionCause; 6] = [
        InterventionCause::SystemOverride,
        InterventionCause::SteeringOverride,
        InterventionCause::AccelOverride,
        InterventionCause::BrakeOverride,
        InterventionCause::UserInteraction,
        InterventionCause::Torque,
    ];

    pub const fn index(self) -> usize {
        self as usize
    }

    pub const fn as_str(self) -> &'static str {
        match self {
            InterventionCause::SystemOverride => "system_override",
            InterventionCause::SteeringOverride => "steering_override",
            InterventionCause::AccelOverride => "accel_override",
            InterventionCause::BrakeOverride => "brake_override",
            InterventionCause::UserInteraction => "user_interaction",
            InterventionCause::Torque => "torque",
        }
    }
}

/// One intervention, as logged and appended to the intervention log
/// (published 50 ms after detection, once its cause and torque are
/// complete; `t_ns` is the detection time).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct InterventionRecord {
    pub t_ns: u64,
    pub cause: InterventionCause,
    /// STEERING_AUX_RPT RAW_TORQUE (DBC-scaled, unit uncertain): the largest
    /// in magnitude from the last report before detection to 50 ms after.
    pub raw_torque: f64,
    pub commanded_angle_rad: f64,
    pub measured_angle_rad: f64,
    /// The model's latest setpoint.
    pub setpoint_angle_rad: f64,
    /// VEHICLE_SPEED_RPT, if a valid one was received.
    pub speed_m_s: Option<f64>,
    /// Position supplied by the caller (map frame), if any.
    pub position_x_m: Option<f64>,
    pub position_y_m: Option<f64>,
    /// How long the node had been engaged.
    pub engaged_for_ns: u64,
}

#[derive(Clone, Debug)]
pub struct InterventionDetector {
    torque_threshold_raw: f64,
    torque_duration_ns: u64,
    use_user_interaction: bool,
    prev_system_override: bool,
    prev_steering_override: bool,
    prev_accel_override: bool,
    prev_brake_override: bool,
    prev_user_interaction: bool,
    torque_above_since_ns: Option<u64>,
    last_raw_torque: f64,
    /// Since when no driver input (torque, interaction) has been seen.
    quiet_since_ns: Option<u64>,
    torque_invalid_samples: u64,
}

impl InterventionDetector {
    pub fn new(
        torque_threshold_raw: f64,
        torque_duration_ns: u64,
        use_user_interaction: bool,
    ) -> Self {
        Self {
            torque_threshold_raw,
            torque_duration_ns,
            use_user_interaction,
            prev_system_override: false,
            prev_steering_override: false,
            prev_accel_override: false,
            prev_brake_override: false,
            prev_user_interaction: false,
            torque_above_since_ns: None,
            last_raw_torque: 0.0,
            quiet_since_ns: Some(0),
            torque_invalid_samples: 0,
        }
    }

    pub fn on_global(&mut self, r: &GlobalRpt, armed: bool) -> Option<InterventionCause> {
        let rising = r.system_override_active && !self.prev_system_override;
        self.prev_system_override = r.system_override_active;
        (armed && rising).then_some(InterventionCause::SystemOverride)
    }

    pub fn on_steering(&mut self, r: &SteeringRpt, armed: bool) -> Option<InterventionCause> {
        let rising = r.status.override_active && !self.prev_steering_override;
        self.prev_steering_override = r.status.override_active;
        (armed && rising).then_some(InterventionCause::SteeringOverride)
    }

    pub fn on_pedal(
        &mut self,
        r: &PedalRpt,
        brake: bool,
        armed: bool,
    ) -> Option<InterventionCause> {
        let prev = if brake {
            &mut self.prev_brake_override
        } else {
            &mut self.prev_accel_override
        };
        let rising = r.status.override_active && !*prev;
        *prev = r.status.override_active;
        let cause = if brake {
            InterventionCause::BrakeOverride
        } else {
            InterventionCause::AccelOverride
        };
        (armed && rising).then_some(cause)
    }

    pub fn on_aux(
        &mut self,
        r: &SteeringAuxRpt,
        now_ns: u64,
        armed: bool,
    ) -> Option<InterventionCause> {
        let interaction = r.user_interaction && r.user_interaction_valid;
        let rising_interaction = interaction && !self.prev_user_interaction;
        self.prev_user_interaction = interaction;
        let torque_ok = r.raw_torque_valid && r.raw_torque.is_finite();
        if !torque_ok {
            self.torque_invalid_samples += 1;
        } else {
            self.last_raw_torque = r.raw_torque;
        }
        let above = torque_ok && r.raw_torque.abs() >= self.torque_threshold_raw;
        if above {
            self.torque_above_since_ns.get_or_insert(now_ns);
        } else {
            self.torque_above_since_ns = None;
        }
        if above || interaction {
            self.quiet_since_ns = None;
        } else {
            self.quiet_since_ns.get_or_insert(now_ns);
        }
        if !armed {
            return None;
        }
        if self.use_user_interaction && rising_interaction {
            return Some(InterventionCause::UserInteraction);
        }
        match self.torque_above_since_ns {
            Some(since) if now_ns.saturating_sub(since) >= self.torque_duration_ns => {
                Some(InterventionCause::Torque)
            }
            _ => None,
        }
    }

    /// Whether the driver is on the wheel now (torque over threshold or
    /// USER_INTERACTION in the latest AUX report).
    pub fn driver_active(&self) -> bool {
        self.quiet_since_ns.is_none()
    }

    /// Since when the driver has been off the wheel, if they are.
    pub fn quiet_since_ns(&self) -> Option<u64> {
        self.quiet_since_ns
    }

    pub fn last_raw_torque(&self) -> f64 {
        self.last_raw_torque
    }

    pub fn torque_invalid_samples(&self) -> u64 {
        self.torque_invalid_samples
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn aux(torque: f64, interaction: bool) -> SteeringAuxRpt {
        SteeringAuxRpt {
            raw_torque: torque,
            user_interaction: interaction,
            raw_torque_valid: true,
            user_interaction_valid: true,
            ..Default::default()
        }
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn torque_must_last_the_configured_time() {
        let mut d = InterventionDetector::new(2.0, 100 * MS, true);
        assert_eq!(d.on_aux(&aux(3.0, false), 0, true), None);
        assert_eq!(d.on_aux(&aux(-3.0, false), 50 * MS, true), None);
        assert_eq!(
            d.on_aux(&aux(1.0, false), 80 * MS, true),
            None,
            "dip resets the timer"
        );
        assert_eq!(d.on_aux(&aux(3.0, false), 90 * MS, true), None);
        assert_eq!(d.on_aux(&aux(3.0, false), 189 * MS, true), None);
        assert_eq!(
            d.on_aux(&aux(3.0, false), 190 * MS, true),
            Some(InterventionCause::Torque)
        );
        assert_eq!(d.last_raw_torque(), 3.0);
    }

    #[test]
    fn edges_only_while_armed_and_only_rising() {
        let mut d = InterventionDetector::new(2.0, 100 * MS, true);
        let mut g = GlobalRpt {
            system_override_active: true,
            ..Default::default()
        };
        assert_eq!(
            d.on_global(&g, false),
            None,
            "latched while disengaged: not an edge later"
        );
        assert_eq!(d.on_global(&g, true), None);
        g.system_override_active = false;
        assert_eq!(d.on_global(&g, true), None);
        g.system_override_active = true;
        assert_eq!(
            d.on_global(&g, true),
            Some(InterventionCause::SystemOverride)
        );
        assert_eq!(d.on_aux(&aux(0.0, true), 0, false), None);
        assert_eq!(d.on_aux(&aux(0.0, false), MS, true), None);
        assert_eq!(
            d.on_aux(&aux(0.0, true), 2 * MS, true),
            Some(InterventionCause::UserInteraction)
        );
    }

    /// The driver is on the wheel while the torque is over the threshold or
    /// USER_INTERACTION is set (either alone), and quiet from the first
    /// report with neither.
    #[test]
    fn driver_active_on_torque_or_interaction_and_quiet_since_the_first_quiet_report() {
        let mut d = InterventionDetector::new(2.0, 100 * MS, true);
        assert!(!d.driver_active());
        assert_eq!(d.quiet_since_ns(), Some(0));
        d.on_aux(&aux(2.5, false), 10 * MS, false);
        assert!(d.driver_active(), "torque alone");
        assert_eq!(d.quiet_since_ns(), None);
        d.on_aux(&aux(0.5, false), 20 * MS, false);
        assert!(!d.driver_active());
        assert_eq!(d.quiet_since_ns(), Some(20 * MS));
        d.on_aux(&aux(0.1, false), 30 * MS, false);
        assert_eq!(
            d.quiet_since_ns(),
            Some(20 * MS),
            "since the first quiet report"
        );
        d.on_aux(&aux(0.0, true), 40 * MS, false);
        assert!(d.driver_active(), "interaction alone");
        d.on_aux(&aux(0.0, false), 55 * MS, false);
        assert_eq!(d.quiet_since_ns(), Some(55 * MS));
        assert_eq!(d.last_raw_torque(), 0.0);
    }

    /// Accel and brake overrides: each pedal's own rising edge, while armed.
    #[test]
    fn pedal_overrides_are_edges_of_their_own_pedal() {
        let mut d = InterventionDetector::new(2.0, 100 * MS, true);
        let rpt = |over: bool| PedalRpt {
            status: crate::pacmod::messages::SystemStatus {
                override_active: over,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(d.on_pedal(&rpt(false), true, true), None);
        assert_eq!(
            d.on_pedal(&rpt(true), true, true),
            Some(InterventionCause::BrakeOverride)
        );
        assert_eq!(d.on_pedal(&rpt(true), true, true), None, "no new edge");
        // the brake's latch is not the accelerator's
        assert_eq!(
            d.on_pedal(&rpt(true), false, true),
            Some(InterventionCause::AccelOverride)
        );
        assert_eq!(d.on_pedal(&rpt(false), false, true), None);
        assert_eq!(d.on_pedal(&rpt(true), false, false), None, "disarmed");
        assert_eq!(
            d.on_pedal(&rpt(true), false, true),
            None,
            "latched while disarmed"
        );
    }

    /// `index` is the position in `ALL` and `as_str` the serialised name,
    /// one per cause.
    #[test]
    fn causes_have_their_index_and_their_serialised_name() {
        let mut names = std::collections::HashSet::new();
        for (i, c) in InterventionCause::ALL.iter().enumerate() {
            assert_eq!(c.index(), i);
            let json = serde_json::to_string(c).expect("serialises");
            assert_eq!(json, format!("\"{}\"", c.as_str()));
            assert!(names.insert(c.as_str()));
        }
    }

    #[test]
    fn invalid_torque_is_ignored_and_counted() {
        let mut d = InterventionDetector::new(2.0, 0, true);
        let mut a = aux(30.0, false);
        a.raw_torque_valid = false;
        assert_eq!(d.on_aux(&a, 0, true), None);
        assert_eq!(d.torque_invalid_samples(), 1);
        // a non-finite torque is invalid too; a valid one is not counted
        assert_eq!(d.on_aux(&aux(f64::NAN, false), MS, true), None);
        assert_eq!(d.on_aux(&aux(0.5, false), 2 * MS, true), None);
        assert_eq!(d.torque_invalid_samples(), 2);
        assert_eq!(d.last_raw_torque(), 0.5);
    }
}
