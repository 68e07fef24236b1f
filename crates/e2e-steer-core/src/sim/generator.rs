//! A seeded procedural road generator: straights, curves down to a minimum
//! radius, S-bends, with clothoid transitions (curvature ramps linearly),
//! gravel or asphalt, and optional side roads that branch left or right
//! off straight stretches (the expert goes straight on). The same options
//! and seed give the same road on every machine: the random numbers come
//! from a SplitMix64 sequence, not from a library whose algorithm may change.

use super::line::Line;
use super::track::{
    Road, RoadStyle, SideRoadWorld, SpeedProfile, TrackError, END_MARGIN_M, LINE_STEP_M,
};
use crate::synth::noise::hash64;
use serde::{Deserialize, Serialize};

/// Options of the generator (the scenario file's `track.generator`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeneratorOptions {
    pub seed: u64,
    /// Length of the driven stretch, m.
    pub length_m: f64,
    pub style: RoadStyle,
    /// Asphalt: lane width; gravel: road width, m.
    pub lane_width_m: f64,
    /// Tightest curve radius, m (the paper's rally stage has ~25 m hairpins).
    pub min_radius_m: f64,
    /// Gentlest curve radius, m.
    pub max_radius_m: f64,
    /// Share of the length on straights (0..1).
    pub straight_share: f64,
    /// Probability that a curve is followed at once by one the other way.
    pub s_bend_probability: f64,
    /// Curvature ramps (clothoids) are this long, m.
    pub transition_m: f64,
    /// Side roads, spread evenly over the driven stretch, each in the
    /// middle of a straight of `side_road_min_straight_m` (at least 60 m).
    pub side_roads: usize,
    pub side_road_min_straight_m: f64,
    /// Angle between the road and a side road, degrees (drawn uniformly).
    pub side_road_angle_deg: (f64, f64),
    pub side_road_width_m: f64,
    pub speed: SpeedProfile,
}

impl Default for GeneratorOptions {
    fn default() -> Self {
        Self {
            seed: 1,
            length_m: 1000.0,
            style: RoadStyle::Gravel,
            lane_width_m: 4.0,
            min_radius_m: 25.0,
            max_radius_m: 250.0,
            straight_share: 0.35,
            s_bend_probability: 0.3,
            transition_m: 12.0,
            side_roads: 0,
            side_road_min_straight_m: 60.0,
            side_road_angle_deg: (35.0, 90.0),
            side_road_width_m: 4.0,
            speed: SpeedProfile::default(),
        }
    }
}

/// A deterministic uniform sequence (SplitMix64).
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(1);
        (hash64(self.0) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// Piecewise-linear curvature knots (s, k).
#[derive(Clone, Debug, Default)]
struct Knots(Vec<(f64, f64)>);

impl Knots {
    fn end(&self) -> f64 {
        self.0.last().map_or(0.0, |k| k.0)
    }
    fn last_k(&self) -> f64 {
        self.0.last().map_or(0.0, |k| k.1)
    }
    /// Ramps to `k` over `ramp_m`, then holds it for `hold_m`.
    fn push(&mut self, k: f64, ramp_m: f64, hold_m: f64) {
        let s = self.end();
        if ramp_m > 0.0 {
            self.0.push((s + ramp_m, k));
        }
        self.0.push((self.end() + hold_m, k));
    }
    fn at(&self, s: f64) -> f64 {
        let k = &self.0;
        match k.iter().position(|&(ks, _)| ks > s) {
            None => self.last_k(),
            Some(0) => k[0].1,
            Some(i) => {
                let ((s0, k0), (s1, k1)) = (k[i - 1], k[i]);
                if s1 > s0 {
                    k0 + (k1 - k0) * (s - s0) / (s1 - s0)
                } else {
                    k1
                }
            }
        }
    }
}

/// Generates a road (see the module documentation).
pub fn generate(opts: &GeneratorOptions) -> Result<Road, TrackError> {
    let o = opts;
    let bad = |m: String| Err(TrackError::Invalid(m));
    if !(o.length_m.is_finite() && (50.0..=200_000.0).contains(&o.length_m)) {
        return bad(format!("length_m {} must be within 50..200000", o.length_m));
    }
    if !(o.min_radius_m.is_finite() && o.min_radius_m >= 10.0 && o.max_radius_m >= o.min_radius_m) {
        return bad(format!(
            "radii must satisfy 10 <= min_radius_m ({}) <= max_radius_m ({})",
            o.min_radius_m, o.max_radius_m
        ));
    }
    if !(0.0..=1.0).contains(&o.straight_share) || !(0.0..=1.0).contains(&o.s_bend_probability) {
        return bad("straight_share and s_bend_probability must be within 0..1".into());
    }
    let (a_lo, a_hi) = o.side_road_angle_deg;
    if !(10.0..=170.0).contains(&a_lo) || !(a_lo..=170.0).contains(&a_hi) {
        return bad("side_road_angle_deg must be (lo, hi) within 10..170".into());
    }
    let mut rng = Rng(hash64(o.seed ^ 0x7EAC_0AD5));
    let total = o.length_m + 2.0 * END_MARGIN_M;
    let ramp = o.transition_m.max(1.0);
    let mut knots = Knots(vec![(0.0, 0.0)]);
    // straight start (margin + 40 m), so the car starts on a straight
    knots.push(0.0, 0.0, END_MARGIN_M + 40.0);
    // side roads sit in the middle of straights made for them, spread
    // evenly over the driven stretch
    let min_straight = o.side_road_min_straight_m.max(20.0);
    let mut junction_targets: Vec<f64> = (0..o.side_roads)
        .map(|i| END_MARGIN_M + o.length_m * (i as f64 + 1.0) / (o.side_roads as f64 + 1.0))
        .collect();
    junction_targets.reverse();
    let mut junctions: Vec<f64> = Vec::new();
    let mut heading = 0.0f64;
    while knots.end() < total {
        if let Some(&target) = junction_targets.last() {
            if knots.end() + ramp + 0.5 * min_straight >= target {
                junction_targets.pop();
                let s0 = knots.end() + ramp;
                knots.push(0.0, ramp, min_straight.max(60.0));
                junctions.push(0.5 * (s0 + knots.end()));
                continue;
            }
        }
        if rng.next_f64() < o.straight_share {
            let len = rng.range(25.0, 140.0);
            knots.push(0.0, ramp, len);
            continue;
        }
        // curvature uniform in 1/R between the radii
        let kmin = 1.0 / o.max_radius_m;
        let kmax = 1.0 / o.min_radius_m;
        let k = rng.range(kmin, kmax);
        // turn angle 20..110 degrees
        let turn = rng.range(20f64, 110.0).to_radians();
        let hold = (turn / k - ramp).max(5.0);
        // prefer turning back towards the initial direction: no loops
        let back = -heading.signum();
        let sign = if heading.abs() > 0.6 || rng.next_f64() < 0.6 {
            if back == 0.0 {
                1.0
            } else {
                back
            }
        } else if rng.next_f64() < 0.5 {
            1.0
        } else {
            -1.0
        };
        knots.push(sign * k, ramp, hold);
        heading += sign * k * (hold + ramp);
        if rng.next_f64() < o.s_bend_probability {
            let k2 = rng.range(kmin, kmax);
            let hold2 = (rng.range(20f64, 90.0).to_radians() / k2 - ramp).max(5.0);
            knots.push(-sign * k2, 2.0 * ramp, hold2);
            heading -= sign * k2 * (hold2 + ramp);
        }
    }
    // then straight (the road past the end of the driven stretch)
    knots.push(0.0, ramp, 60.0);
    let centre = Line::from_curvature((0.0, 0.0, 0.0), knots.end(), LINE_STEP_M, |s| knots.at(s))?;
    let driven_end = END_MARGIN_M + o.length_m;
    let mut side_roads = Vec::new();
    for s in junctions {
        if s > driven_end - 30.0 {
            continue;
        }
        let p = centre.at(s);
        let angle = rng.range(a_lo, a_hi).to_radians();
        let side = if rng.next_f64() < 0.5 { 1.0 } else { -1.0 };
        side_roads.push(SideRoadWorld {
            x_m: p.x_m,
            y_m: p.y_m,
            heading_rad: p.heading_rad + side * angle,
            width_m: o.side_road_width_m,
            length_m: 150.0,
        });
    }
    if side_roads.len() < o.side_roads {
        return bad(format!(
            "only {} of {} side roads fit on {} m (longer track or fewer side roads)",
            side_roads.len(),
            o.side_roads,
            o.length_m
        ));
    }
    Road::from_centre(
        format!("procedural-{}", o.seed),
        o.style,
        o.lane_width_m,
        centre,
        (END_MARGIN_M, driven_end),
        side_roads,
        &o.speed,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::track::Direction;

    #[test]
    fn same_seed_same_road_and_curves_within_limits() {
        let o = GeneratorOptions {
            length_m: 2000.0,
            side_roads: 2,
            ..Default::default()
        };
        let a = generate(&o).unwrap();
        let b = generate(&o).unwrap();
        assert_eq!(a.centre(), b.centre());
        let c = generate(&GeneratorOptions {
            seed: 2,
            ..o.clone()
        })
        .unwrap();
        assert_ne!(a.centre(), c.centre());
        let kmax = a
            .centre()
            .points()
            .iter()
            .map(|p| p.curvature_1_m.abs())
            .fold(0.0, f64::max);
        assert!(kmax <= 1.0 / 25.0 + 1e-9 && kmax > 1.0 / 250.0, "{kmax}");
        assert!(
            (a.driven_length_m() - 2000.0).abs() < 1e-9,
            "{}",
            a.driven_length_m()
        );
        assert_eq!(a.side_roads().len(), 2);
        let t = a.track(Direction::Forward).unwrap();
        for sr in t.side_roads() {
            assert!(sr.s_m > t.start_s_m() && sr.s_m < t.end_s_m());
            // on a straight
            assert!(t.expert().at(sr.s_m).curvature_1_m.abs() < 1e-9);
        }
        // speeds: the tightest curve is driven at sqrt(a_lat R)
        let vmin = (0..2000)
            .map(|i| t.expert_speed_m_s(t.start_s_m() + i as f64))
            .fold(f64::INFINITY, f64::min);
        assert!(
            vmin >= (2.0f64 * 25.0).sqrt() - 0.2 && vmin < 12.0,
            "{vmin}"
        );
    }
}
