//! Off-route handling in closed loop: the pose leaves the route (a GNSS
//! jump), the core holds the last target, ramps it down, the car stops and
//! the core asks once to disengage, naming the cause. A stale speed report
//! also disengages.

mod speed_common;

use e2e_steer::speed::{
    LongitudinalPlant, LostReason, PlantParams, RoutePhase, SpeedCore, SpeedDisengageCause,
    SpeedParams,
};
use speed_common::out_and_back;

const DT_NS: u64 = 33_333_333;

#[test]
fn leaving_the_route_holds_ramps_down_stops_and_disengages_with_cause() {
    let route = out_and_back(2000.0, 3.5);
    let params = SpeedParams::default();
    let (hold_s, ramp) = (
        params.off_route.hold_s.get(),
        params.off_route.ramp_decel_m_s2.get(),
    );
    let mut core = SpeedCore::new(params, &route.trajectory()).unwrap();
    let mut plant = LongitudinalPlant::new(PlantParams::default(), 0.0);
    let jump_s = 40.0;
    let mut disengaged = Vec::new();
    let mut speed_at_jump = 0.0;
    let mut max_raw_after = 0.0f64;
    for k in 0..(90 * 30) {
        let now_ns = k * DT_NS;
        let t_s = now_ns as f64 * 1e-9;
        let (x, y, yaw, _) = route.at(plant.distance_m());
        // After the jump the pose is 60 m to the side of the road.
        let off = if t_s >= jump_s { 60.0 } else { 0.0 };
        core.on_pose(x, y + off, yaw, now_ns);
        core.on_speed_report(plant.speed_m_s(), true, now_ns);
        let engaged = disengaged.is_empty();
        let out = core.tick(now_ns, engaged);
        assert!(out.pedals.accel_ratio == 0.0 || out.pedals.brake_ratio == 0.0);
        if t_s < jump_s {
            speed_at_jump = out.target.speed_m_s;
        } else if t_s < jump_s + hold_s - 0.05 {
            // Holding: the target stays where it was.
            assert!((out.raw_target_m_s - 9.6).abs() < 1e-9, "t {t_s}: {out:?}");
            assert!(
                matches!(out.phase, RoutePhase::Holding { .. }),
                "{:?}",
                out.phase
            );
        } else if engaged {
            max_raw_after = max_raw_after.max(out.raw_target_m_s);
            let expect = (9.6 - ramp * (t_s - jump_s - hold_s)).max(0.0);
            assert!(
                (out.raw_target_m_s - expect).abs() < 0.1,
                "t {t_s}: {} vs {expect}",
                out.raw_target_m_s
            );
        }
        if let Some(cause) = out.disengage {
            disengaged.push((t_s, cause, plant.speed_m_s()));
        }
        plant.step(
            out.pedals.accel_ratio,
            out.pedals.brake_ratio,
            DT_NS as f64 * 1e-9,
        );
    }
    assert!(
        (speed_at_jump - 9.6).abs() < 0.05,
        "cruising target {speed_at_jump}"
    );
    assert_eq!(disengaged.len(), 1, "{disengaged:?}");
    let (t_s, cause, v) = disengaged[0];
    // Ramp 9.6 m/s at 1 m/s^2 after a 2 s hold: target 0 at ~51.6 s.
    assert!((51.5..56.0).contains(&t_s), "disengaged at {t_s}");
    assert!(v <= 0.2, "car still at {v} m/s when disengaging");
    match cause {
        SpeedDisengageCause::OffRoute(LostReason::TooFar {
            distance_m,
            max_distance_m,
        }) => {
            assert!(distance_m > 50.0 && max_distance_m == 10.0);
        }
        other => panic!("wrong cause {other:?}"),
    }
    assert!(
        cause.to_string().contains("off the expert route"),
        "{cause}"
    );
}

#[test]
fn stale_speed_report_disengages_and_releases_the_accelerator() {
    let route = out_and_back(500.0, 3.5);
    let mut core = SpeedCore::new(SpeedParams::default(), &route.trajectory()).unwrap();
    let mut last = None;
    let mut final_pedals = None;
    let mut prev_accel = f64::MAX;
    for k in 0..60u64 {
        let now_ns = k * DT_NS;
        core.on_pose(10.0, 0.0, 0.0, now_ns);
        if k < 30 {
            core.on_speed_report(5.0, true, now_ns);
        }
        let out = core.tick(now_ns, true);
        if k >= 36 {
            // Without a speed the accelerator only goes down.
            assert!(
                out.pedals.accel_ratio <= prev_accel,
                "{k}: {:?}",
                out.pedals
            );
            prev_accel = out.pedals.accel_ratio;
        }
        final_pedals = Some(out.pedals);
        if let Some(c) = out.disengage {
            assert!(last.is_none(), "reported twice");
            last = Some((k, c, out.pedals));
        }
    }
    let (k, cause, pedals) = last.expect("no disengage on a stale speed report");
    // Last report at k = 29; timeout 0.2 s = 6 slots.
    assert!((35..=37).contains(&k), "{k}");
    assert!(matches!(
        cause,
        SpeedDisengageCause::SpeedReportStale { age_ns: Some(_) }
    ));
    assert!(
        pedals.brake_ratio == 0.0 || pedals.accel_ratio == 0.0,
        "{pedals:?}"
    );
    assert_eq!(
        final_pedals.map(|p| p.accel_ratio),
        Some(0.0),
        "accelerator not released"
    );
}
