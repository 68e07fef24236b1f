//! What a model returns: the angle and the distribution it was chosen from.

use serde::Serialize;

use super::decode::Grid;

/// Grid values are probabilities (higher = better) or energies (lower = better).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GridKind {
    Probabilities,
    Energies,
}

/// The distribution behind an angle; borrows buffers owned by the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distribution<'a> {
    None,
    Grid {
        grid: Grid,
        kind: GridKind,
        values: &'a [f32],
    },
    Mixture {
        weights: &'a [f32],
        means_rad: &'a [f32],
        sigmas_rad: &'a [f32],
    },
}

/// One mode of a distribution: angle and score (probability, energy or
/// mixture weight); `sigma_rad` for mixture components.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Mode {
    pub angle_rad: f32,
    pub score: f32,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma_rad: Option<f32>,
}

/// One inference result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction<'a> {
    /// Steering-wheel angle, rad, positive = left.
    pub angle_rad: f32,
    pub distribution: Distribution<'a>,
}

impl Distribution<'_> {
    /// The `k` best modes: local maxima of probabilities / local minima of
    /// energies over the grid (best first), or the mixture components by
    /// weight. Empty for [`Distribution::None`]. Allocates (diagnostics only).
    pub fn top_modes(&self, k: usize) -> Vec<Mode> {
        let mut modes = Vec::new();
        match *self {
            Distribution::None => {}
            Distribution::Grid { grid, kind, values } => {
                let better = |a: f32, b: f32| match kind {
                    GridKind::Probabilities => a > b,
                    GridKind::Energies => a < b,
                };
                let n = values.len();
                for i in 0..n {
                    let v = values[i];
                    // A plateau counts once: strictly better than the left
                    // neighbour, at least as good as the right one.
                    let left_ok = i == 0 || better(v, values[i - 1]);
                    let right_ok = i + 1 == n || !better(values[i + 1], v);
                    if left_ok && right_ok {
                        modes.push(Mode {
                            angle_rad: grid.value(i),
                            score: v,
                            sigma_rad: None,
                        });
                    }
                }
                modes.sort_by(|a, b| {
                    let o = a.score.total_cmp(&b.score);
                    match kind {
                        GridKind::Probabilities => o.reverse(),
                        GridKind::Energies => o,
                    }
                });
            }
            Distribution::Mixture {
                weights,
                means_rad,
                sigmas_rad,
            } => {
                for ((&w, &m), &s) in weights.iter().zip(means_rad).zip(sigmas_rad) {
                    modes.push(Mode {
                        angle_rad: m,
                        score: w,
                        sigma_rad: Some(s),
                    });
                }
                modes.sort_by(|a, b| b.score.total_cmp(&a.score));
            }
        }
        modes.truncate(k);
        modes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_modes_are_local_extrema_best_first() {
        let grid = Grid {
            min: 0.0,
            max: 4.0,
            n: 5,
        };
        let p = [0.1, 0.3, 0.1, 0.4, 0.1];
        let d = Distribution::Grid {
            grid,
            kind: GridKind::Probabilities,
            values: &p,
        };
        let m = d.top_modes(3);
        assert_eq!(m.len(), 2);
        assert_eq!((m[0].angle_rad, m[1].angle_rad), (3.0, 1.0));
        let e = [5.0, 1.0, 1.0, 3.0, 0.5];
        let d = Distribution::Grid {
            grid,
            kind: GridKind::Energies,
            values: &e,
        };
        let m = d.top_modes(3);
        assert_eq!(
            m.iter().map(|m| m.angle_rad).collect::<Vec<_>>(),
            [4.0, 1.0]
        );
    }

    #[test]
    fn mixture_modes_by_weight() {
        let d = Distribution::Mixture {
            weights: &[0.2, 0.5, 0.3],
            means_rad: &[-1.0, 0.0, 1.0],
            sigmas_rad: &[0.1, 0.2, 0.3],
        };
        let m = d.top_modes(2);
        assert_eq!(m.len(), 2);
        assert_eq!((m[0].angle_rad, m[0].sigma_rad), (0.0, Some(0.2)));
        assert_eq!(m[1].angle_rad, 1.0);
        assert!(Distribution::None.top_modes(3).is_empty());
    }
}
