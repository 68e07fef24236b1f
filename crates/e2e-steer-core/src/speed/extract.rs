//! Building an expert trajectory from a recording (pure; the
//! `trajectory extract` command reads the bag and calls this).
//!
//! Every pose becomes a point; the speed (and optionally the steering-wheel
//! angle) is interpolated linearly in time at the pose's stamp from the two
//! samples around it. Poses with no speed sample on both sides within
//! `max_gap_ns` are dropped (counted), as are poses closer than
//! `min_spacing_m` to the last kept one (to thin out standstill), and poses
//! with a repeated or out-of-order stamp.

use super::trajectory::{Trajectory, TrajectoryError, TrajectoryPoint};

/// A recorded pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSample {
    pub t_ns: u64,
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

/// A recorded scalar (speed in m/s, steering-wheel angle in rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScalarSample {
    pub t_ns: u64,
    pub value: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExtractOptions {
    /// Largest gap between the two samples a value is interpolated from.
    pub max_gap_ns: u64,
    /// Drop poses closer than this to the last kept one (0 keeps all).
    pub min_spacing_m: f64,
    /// Fewest points the result must have.
    pub min_points: usize,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        Self {
            max_gap_ns: 500_000_000,
            min_spacing_m: 0.0,
            min_points: super::trajectory::MIN_POINTS,
        }
    }
}

/// What happened to the input.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExtractStats {
    pub poses: usize,
    pub speed_samples: usize,
    pub kept: usize,
    pub dropped_no_speed: usize,
    pub dropped_spacing: usize,
    pub dropped_time: usize,
}

/// Linear interpolation of sorted samples at `t_ns`.
fn interpolate(samples: &[ScalarSample], t_ns: u64, max_gap_ns: u64) -> Option<f64> {
    let i = samples.partition_point(|s| s.t_ns < t_ns);
    if let Some(s) = samples.get(i) {
        if s.t_ns == t_ns {
            return Some(s.value);
        }
    }
    let (a, b) = (samples.get(i.checked_sub(1)?)?, samples.get(i)?);
    if b.t_ns - a.t_ns > max_gap_ns {
        return None;
    }
    let f = (t_ns - a.t_ns) as f64 / (b.t_ns - a.t_ns) as f64;
    Some(a.value + f * (b.value - a.value))
}

fn sorted(samples: &[ScalarSample]) -> Vec<ScalarSample> {
    let mut v: Vec<_> = samples
        .iter()
        .copied()
        .filter(|s| s.value.is_finite())
        .collect();
    v.sort_by_key(|s| s.t_ns);
    v
}

/// Build a trajectory (named `name` in errors) from poses and speeds.
pub fn build_trajectory(
    poses: &[PoseSample],
    speeds: &[ScalarSample],
    steering: Option<&[ScalarSample]>,
    opts: &ExtractOptions,
    name: &str,
) -> Result<(Trajectory, ExtractStats), TrajectoryError> {
    let mut stats = ExtractStats {
        poses: poses.len(),
        speed_samples: speeds.len(),
        ..Default::default()
    };
    let speeds = sorted(speeds);
    let steering = steering.map(sorted);
    let mut poses: Vec<_> = poses.to_vec();
    poses.sort_by_key(|p| p.t_ns);
    let mut out: Vec<TrajectoryPoint> = Vec::with_capacity(poses.len());
    for p in &poses {
        if !(p.x_m.is_finite() && p.y_m.is_finite() && p.yaw_rad.is_finite()) {
            stats.dropped_no_speed += 1;
            continue;
        }
        if out.last().and_then(|l| l.t_ns).is_some_and(|t| t >= p.t_ns) {
            stats.dropped_time += 1;
            continue;
        }
        let Some(speed) = interpolate(&speeds, p.t_ns, opts.max_gap_ns) else {
            stats.dropped_no_speed += 1;
            continue;
        };
        if let Some(last) = out.last() {
            if (p.x_m - last.x_m).hypot(p.y_m - last.y_m) < opts.min_spacing_m {
                stats.dropped_spacing += 1;
                continue;
            }
        }
        let steering_angle_rad = steering
            .as_deref()
            .and_then(|s| interpolate(s, p.t_ns, opts.max_gap_ns));
        out.push(TrajectoryPoint {
            t_ns: Some(p.t_ns),
            x_m: p.x_m,
            y_m: p.y_m,
            yaw_rad: p.yaw_rad,
            // A reversing car reports a negative speed; the expert's speed is its magnitude.
            speed_m_s: speed.abs(),
            steering_angle_rad,
        });
    }
    // The steering column must be all-or-nothing for the CSV writer.
    if out.iter().any(|p| p.steering_angle_rad.is_none()) {
        out.iter_mut().for_each(|p| p.steering_angle_rad = None);
    }
    stats.kept = out.len();
    Ok((Trajectory::from_points(out, name, opts.min_points)?, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_speed_in_time_and_drops_uncovered_poses() {
        let poses: Vec<_> = (0..20)
            .map(|i| PoseSample {
                t_ns: i * 50_000_000,
                x_m: i as f64,
                y_m: 0.0,
                yaw_rad: 0.0,
            })
            .collect();
        // Speed at 10 Hz from 0.1 s: v = 2 t + 1.
        let speeds: Vec<_> = (1..=9)
            .map(|i| ScalarSample {
                t_ns: i * 100_000_000,
                value: 2.0 * (i as f64 * 0.1) + 1.0,
            })
            .collect();
        let opts = ExtractOptions {
            min_points: 5,
            ..Default::default()
        };
        let (traj, stats) = build_trajectory(&poses, &speeds, None, &opts, "mem").unwrap();
        // Poses 2..=18 (0.1 .. 0.9 s) are covered.
        assert_eq!(stats.kept, 17);
        assert_eq!(stats.dropped_no_speed, 3);
        for p in traj.points() {
            let t = p.t_ns.unwrap() as f64 * 1e-9;
            assert!((p.speed_m_s - (2.0 * t + 1.0)).abs() < 1e-9);
        }
        // A gap larger than max_gap drops the poses inside it.
        let sparse = [speeds[0], speeds[8]];
        let opts = ExtractOptions {
            min_points: 1,
            max_gap_ns: 200_000_000,
            ..Default::default()
        };
        let (_, stats) = build_trajectory(&poses, &sparse, None, &opts, "mem").unwrap();
        assert_eq!(stats.kept, 2);
        // Spacing thins points.
        let opts = ExtractOptions {
            min_points: 1,
            min_spacing_m: 3.0,
            ..Default::default()
        };
        let (traj, _) = build_trajectory(&poses, &speeds, None, &opts, "mem").unwrap();
        assert_eq!(traj.len(), 6);
    }
}
