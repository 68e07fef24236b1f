//! Closed loop: SpeedCore (lookup, target shaping, PI + feed-forward) drives
//! the longitudinal plant along a route with a varying expert speed. The
//! plant's parameters differ from the controller's feed-forward model (a
//! heavier, draggier car with slower pedals), the speed report is quantised
//! like VEHICLE_SPEED_RPT (0.01 m/s) and the pose has GNSS-like noise.

mod speed_common;

use e2e_steer::speed::{LongitudinalPlant, PlantParams, SpeedCore, SpeedParams};
use rand::{Rng, SeedableRng};
use speed_common::Route;

/// A gently curving 3 km road; expert speed varies between ~5 and ~13 m/s.
fn route() -> Route {
    let pts: Vec<_> = (0..3000)
        .map(|i| {
            let s = i as f64;
            let v = 10.0 + 2.5 * (s / 300.0 * std::f64::consts::TAU).sin()
                - 3.0 * (-((s - 1500.0) / 120.0).powi(2)).exp();
            (s, 40.0 * (s / 400.0).sin(), v, 0)
        })
        .collect();
    Route::from_xy(&pts)
}

struct Run {
    rms_after_10s_m_s: f64,
    max_over_clipped_m_s: f64,
    max_over_shaped_m_s: f64,
    both_pedals: usize,
    disengages: usize,
}

fn run(plant_params: PlantParams, seconds: f64) -> Run {
    let route = route();
    let params = SpeedParams::default();
    let limits = params.target_limits();
    let mut core = SpeedCore::new(params, &route.trajectory()).unwrap();
    let mut plant = LongitudinalPlant::new(plant_params, 0.0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let dt_ns = 33_333_333u64;
    let steps = (seconds * 30.0) as u64;
    let (mut sq, mut n) = (0.0, 0usize);
    let mut r = Run {
        rms_after_10s_m_s: 0.0,
        max_over_clipped_m_s: f64::MIN,
        max_over_shaped_m_s: f64::MIN,
        both_pedals: 0,
        disengages: 0,
    };
    for k in 0..steps {
        let now_ns = k * dt_ns;
        let (x, y, yaw, expert) = route.at(plant.distance_m());
        let nx = rng.random_range(-0.3..0.3);
        let nyaw = rng.random_range(-0.03..0.03);
        core.on_pose(x + nx * yaw.sin(), y - nx * yaw.cos(), yaw + nyaw, now_ns);
        let reported = (plant.speed_m_s() * 100.0).round() / 100.0;
        core.on_speed_report(reported, true, now_ns);
        let out = core.tick(now_ns, true);
        if out.disengage.is_some() {
            r.disengages += 1;
        }
        if out.pedals.accel_ratio > 0.0 && out.pedals.brake_ratio > 0.0 {
            r.both_pedals += 1;
        }
        plant.step(
            out.pedals.accel_ratio,
            out.pedals.brake_ratio,
            dt_ns as f64 * 1e-9,
        );
        let v = plant.speed_m_s();
        let clipped = limits.clipped(expert);
        r.max_over_clipped_m_s = r.max_over_clipped_m_s.max(v - clipped);
        r.max_over_shaped_m_s = r.max_over_shaped_m_s.max(v - out.target.speed_m_s);
        if now_ns as f64 * 1e-9 >= 10.0 {
            sq += (v - clipped).powi(2);
            n += 1;
        }
    }
    r.rms_after_10s_m_s = (sq / n as f64).sqrt();
    eprintln!(
        "rms after 10 s {:.3} m/s, max over clipped target {:.3} m/s, over shaped {:.3}, distance {:.0} m",
        r.rms_after_10s_m_s, r.max_over_clipped_m_s, r.max_over_shaped_m_s, plant.distance_m()
    );
    r
}

fn check(r: &Run) {
    assert!(
        r.rms_after_10s_m_s <= 0.5,
        "RMS {:.3} m/s",
        r.rms_after_10s_m_s
    );
    assert!(
        r.max_over_clipped_m_s <= 0.5,
        "over target by {:.3} m/s",
        r.max_over_clipped_m_s
    );
    assert_eq!(r.both_pedals, 0, "accelerator and brake together");
    assert_eq!(r.disengages, 0);
}

#[test]
fn tracks_80_percent_of_expert_from_standstill_with_a_mismatched_plant() {
    let plant = PlantParams {
        accel_gain_m_s2: 2.6,
        brake_gain_m_s2: 6.5,
        accel_lag_s: 0.45,
        brake_lag_s: 0.3,
        rolling_m_s2: 0.2,
        aero_1_m: 0.0003,
        grade_rad: 0.0,
    };
    check(&run(plant, 300.0));
}

#[test]
fn tracks_on_a_two_percent_uphill_and_downhill() {
    for grade in [0.02, -0.02] {
        check(&run(
            PlantParams {
                grade_rad: grade,
                ..PlantParams::default()
            },
            120.0,
        ));
    }
}
