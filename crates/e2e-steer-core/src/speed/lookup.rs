//! Direction-aware nearest-neighbour lookup of the expert trajectory.
//!
//! As in the reference stack, each expert point is embedded in 4-D as
//! `[x, y, x + L cos(yaw), y + L sin(yaw)]` (the position and a point `L`
//! metres ahead along the heading, L = 30 m by default) and the vehicle's
//! pose is embedded the same way. On a road driven both ways the two
//! directions are then about `2 L` apart, so the opposite-direction points do
//! not match; at a crossing (a figure-eight) the crossing pass is far away in
//! the heading coordinates. The tree is built once at start (kiddo
//! `ImmutableKdTree`); a query does not allocate.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::trajectory::Trajectory;

/// Default look-ahead `L` of the heading coordinates, as in the reference.
pub const DEFAULT_LOOKAHEAD_M: f64 = 30.0;

/// The nearest expert point to a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LookupMatch {
    /// Index of the matched point in the trajectory.
    pub index: usize,
    /// Distance in the 4-D embedding (m); what the acceptance test uses.
    pub distance_m: f64,
    /// Plain 2-D distance between the pose and the matched point (m).
    pub position_distance_m: f64,
    /// The expert's speed at the matched point.
    pub expert_speed_m_s: f64,
}

/// The expert trajectory indexed for direction-aware lookup.
pub struct DirectionalLookup {
    tree: ImmutableKdTree<f64, 4>,
    /// (x, y, speed) per point, for the result.
    points: Vec<[f64; 3]>,
    lookahead_m: f64,
}

/// Why the lookup could not be built.
#[derive(Debug, thiserror::Error)]
pub enum LookupError {
    #[error("lookup: look-ahead must be finite and >= 0 m, got {0}")]
    BadLookahead(f64),
    #[error("lookup: cannot build the k-d tree over {points} points: {reason}")]
    Build { points: usize, reason: String },
}

fn embed(x_m: f64, y_m: f64, yaw_rad: f64, lookahead_m: f64) -> [f64; 4] {
    let (s, c) = yaw_rad.sin_cos();
    [x_m, y_m, x_m + lookahead_m * c, y_m + lookahead_m * s]
}

impl DirectionalLookup {
    /// Index `trajectory` with heading look-ahead `lookahead_m`.
    pub fn new(trajectory: &Trajectory, lookahead_m: f64) -> Result<Self, LookupError> {
        if !lookahead_m.is_finite() || lookahead_m < 0.0 {
            return Err(LookupError::BadLookahead(lookahead_m));
        }
        let embedded: Vec<[f64; 4]> = trajectory
            .points()
            .iter()
            .map(|p| embed(p.x_m, p.y_m, p.yaw_rad, lookahead_m))
            .collect();
        if embedded.len() > u32::MAX as usize {
            return Err(LookupError::Build {
                points: embedded.len(),
                reason: "more than u32::MAX points".into(),
            });
        }
        let tree = ImmutableKdTree::new_from_slice(&embedded).map_err(|e| LookupError::Build {
            points: embedded.len(),
            reason: format!("{e:?}"),
        })?;
        let points = trajectory
            .points()
            .iter()
            .map(|p| [p.x_m, p.y_m, p.speed_m_s])
            .collect();
        Ok(Self {
            tree,
            points,
            lookahead_m,
        })
    }

    /// The expert point nearest to the pose `(x, y, yaw)` in the 4-D
    /// embedding. Non-finite input gives `None`.
    pub fn nearest(&self, x_m: f64, y_m: f64, yaw_rad: f64) -> Option<LookupMatch> {
        if !(x_m.is_finite() && y_m.is_finite() && yaw_rad.is_finite()) {
            return None;
        }
        let q = embed(x_m, y_m, yaw_rad, self.lookahead_m);
        let nn = self
            .tree
            .query(&q)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        let index = nn.item as usize;
        let [px, py, speed] = *self.points.get(index)?;
        Some(LookupMatch {
            index,
            distance_m: nn.distance.max(0.0).sqrt(),
            position_distance_m: (px - x_m).hypot(py - y_m),
            expert_speed_m_s: speed,
        })
    }

    /// [`Self::nearest`], accepted only within `max_distance_m` (4-D).
    pub fn lookup(
        &self,
        x_m: f64,
        y_m: f64,
        yaw_rad: f64,
        max_distance_m: f64,
    ) -> Result<LookupMatch, Option<LookupMatch>> {
        match self.nearest(x_m, y_m, yaw_rad) {
            Some(m) if m.distance_m <= max_distance_m => Ok(m),
            other => Err(other),
        }
    }

    /// The heading look-ahead in use.
    pub fn lookahead_m(&self) -> f64 {
        self.lookahead_m
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True if no points are indexed (never, for a validated trajectory).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::speed::trajectory::TrajectoryPoint;

    fn line(n: usize) -> Trajectory {
        let pts = (0..n)
            .map(|i| TrajectoryPoint {
                t_ns: None,
                x_m: i as f64,
                y_m: 0.0,
                yaw_rad: 0.0,
                speed_m_s: i as f64,
                steering_angle_rad: None,
            })
            .collect();
        Trajectory::from_points(pts, "line", 1).unwrap()
    }

    #[test]
    fn nearest_matches_brute_force_and_rejects_far_poses() {
        let traj = line(200);
        let lk = DirectionalLookup::new(&traj, 30.0).unwrap();
        let m = lk.nearest(57.3, 0.4, 0.0).unwrap();
        assert_eq!(m.index, 57);
        assert_eq!(m.expert_speed_m_s, 57.0);
        assert!((m.position_distance_m - (0.3f64.hypot(0.4))).abs() < 1e-9);
        // 4-D: both the position and the look-ahead point are 0.3/0.4 off.
        assert!((m.distance_m - (2.0 * 0.25f64).sqrt()).abs() < 1e-9);
        assert!(lk.lookup(57.3, 0.4, 0.0, 1.0).is_ok());
        assert!(lk.lookup(57.0, 20.0, 0.0, 5.0).is_err());
        assert!(lk.nearest(f64::NAN, 0.0, 0.0).is_none());
        assert!(DirectionalLookup::new(&traj, -1.0).is_err());
    }
}
