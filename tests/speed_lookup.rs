//! Direction-aware lookup on a figure-eight and an out-and-back route: on
//! every point of every pass, a pose with lateral offset and heading noise
//! matches the same pass (heading, position and expert speed).

mod speed_common;

use e2e_steer::speed::DirectionalLookup;
use speed_common::{angle_diff, figure_eight, out_and_back, Route};

const MAX_MATCH_M: f64 = 10.0;

/// Query every point of `passes` with each lateral offset and heading
/// noise; count the matches that land on another pass or turn the wrong way.
fn wrong_matches(
    route: &Route,
    lookahead_m: f64,
    passes: &[u8],
    offsets_m: &[f64],
) -> (usize, usize) {
    let lk = DirectionalLookup::new(&route.trajectory(), lookahead_m).unwrap();
    let (mut queries, mut wrong) = (0, 0);
    for i in 0..route.len() {
        if !passes.contains(&route.pass[i]) {
            continue;
        }
        for (k, off) in offsets_m.iter().enumerate() {
            let yaw_noise = [0.0, 0.1, -0.1][k % 3];
            let (nx, ny) = (-route.yaw[i].sin(), route.yaw[i].cos());
            let qx = route.x[i] + off * nx;
            let qy = route.y[i] + off * ny;
            let qyaw = route.yaw[i] + yaw_noise;
            queries += 1;
            let m = match lk.lookup(qx, qy, qyaw, MAX_MATCH_M) {
                Ok(m) => m,
                Err(_) => {
                    wrong += 1;
                    continue;
                }
            };
            let j = m.index;
            // Figure-eight lobes 0/1 and out/back 0/2 are each other's wrong
            // pass; the turnaround (1 on the out-and-back) neighbours both.
            let same_pass = route.pass[j] == route.pass[i]
                || (route.pass[j] == 1 && route.pass[i] != 1 && route.pass.contains(&2));
            let ok = same_pass
                && angle_diff(route.yaw[j], route.yaw[i]) < 0.5
                && m.position_distance_m < 3.0
                && m.expert_speed_m_s == route.speed[j];
            if !ok {
                eprintln!(
                    "query {i} pass {} off {off} -> {j} pass {} {m:?}",
                    route.pass[i], route.pass[j]
                );
                wrong += 1;
            }
        }
    }
    (queries, wrong)
}

#[test]
fn figure_eight_matches_the_right_lobe_on_every_point_and_at_the_crossing() {
    let route = figure_eight(100.0, 1600);
    let (q, wrong) = wrong_matches(&route, 30.0, &[0, 1], &[0.0, 1.0, -1.0]);
    assert_eq!(q, 3 * 1600);
    assert_eq!(wrong, 0, "{wrong} of {q} queries matched the wrong pass");
    // Exactly at the crossing, each heading picks its own pass.
    let lk = DirectionalLookup::new(&route.trajectory(), 30.0).unwrap();
    let first = lk.nearest(0.0, 0.0, std::f64::consts::FRAC_PI_4).unwrap();
    let second = lk
        .nearest(0.0, 0.0, 3.0 * std::f64::consts::FRAC_PI_4)
        .unwrap();
    assert!(angle_diff(route.yaw[first.index], std::f64::consts::FRAC_PI_4) < 0.1);
    assert!(angle_diff(route.yaw[second.index], 3.0 * std::f64::consts::FRAC_PI_4) < 0.1);
}

#[test]
fn out_and_back_matches_the_driving_direction_on_both_passes() {
    // Lanes 3.5 m apart; offsets up to half a lane towards the other lane.
    let route = out_and_back(400.0, 3.5);
    let offsets = [0.0, 1.0, -1.0, 1.7, -1.7];
    let (q, wrong) = wrong_matches(&route, 30.0, &[0, 2], &offsets);
    assert_eq!(q, 2 * 401 * offsets.len());
    assert_eq!(
        wrong, 0,
        "{wrong} of {q} queries matched the wrong direction"
    );
    // The same road in the opposite direction is not accepted at all when
    // only one direction was recorded.
    let out_only = {
        let r = out_and_back(400.0, 0.0);
        let n = 401;
        let pts: Vec<_> = (0..n).map(|i| (r.x[i], r.y[i], r.speed[i], 0)).collect();
        Route::from_xy(&pts)
    };
    let lk = DirectionalLookup::new(&out_only.trajectory(), 30.0).unwrap();
    for x in [20.0, 200.0, 380.0] {
        assert!(lk.lookup(x, 0.0, 0.0, MAX_MATCH_M).is_ok());
        let back = lk.lookup(x, 0.0, std::f64::consts::PI, MAX_MATCH_M);
        assert!(
            back.is_err(),
            "opposite direction accepted at x={x}: {back:?}"
        );
    }
}

#[test]
fn out_and_back_on_one_centre_line_still_separates_directions() {
    // Both passes on the same line (lane 0): position alone is a tie.
    let route = out_and_back(400.0, 0.0);
    let (q, wrong) = wrong_matches(&route, 30.0, &[0, 2], &[0.0, 0.5, -0.5]);
    assert_eq!(wrong, 0, "{wrong} of {q}");
}

#[test]
fn position_only_lookup_fails_the_same_check() {
    // The check above can fail: without the heading coordinates (L = 0)
    // many points of the out-and-back match the other direction.
    let route = out_and_back(400.0, 0.0);
    let (q, wrong) = wrong_matches(&route, 0.0, &[0, 2], &[0.0, 0.5, -0.5]);
    assert!(wrong > q / 10, "only {wrong} of {q} wrong without heading");
}
