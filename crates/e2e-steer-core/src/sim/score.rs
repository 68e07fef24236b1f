//! Scoring a HIL run from its [`RunRecord`], per direction and in total.
//! Definitions (and where they come from) are in docs/hil.md:
//!
//! - distance, autonomous distance and time: from the world samples (30 Hz),
//!   a stretch counting as autonomous when PACMod steering was enabled at
//!   its start;
//! - interventions: the node's own intervention reports (its detection of
//!   the driver's torque / override), per autonomous km and km per
//!   intervention = autonomous distance / interventions (the paper);
//!   disengagements: every enabled -> disabled edge of PACMod steering
//!   except those the operator asked for (the reference's edge count);
//! - crashes (VISTA): |offset| first over the threshold;
//! - whiteness W = sqrt(mean((da/dt)^2)) in deg/s over consecutive pairs
//!   within one autonomous stretch (closed-loop-evaluation facts): W_cmd
//!   over the node's commanded setpoints while engaged, W_eff over the
//!   measured steering-wheel angle of STEERING_RPT while enabled, W_expert
//!   over the expert's steering at the places of the commands' frames;
//! - lateral error against the expert line over the autonomous samples:
//!   MAE, RMSE, max, share over `over_m` (the reference's failure rate);
//!   MAE of the command against the expert's steering at the same place;
//! - side-road swerve: the largest offset toward a side road within
//!   `swerve_window_m` of its mouth, autonomous samples;
//! - latency: frame capture -> STEERING_CMD with its setpoint on the bus.

use super::record::{RunEvent, RunRecord};
use super::track::Direction;
use serde::Serialize;
use std::collections::BTreeMap;

/// Scoring constants (the scenario's `scoring:`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScoreParams {
    /// Lateral error counted as a failure above this, m.
    pub over_m: f64,
    /// Swerve window either side of a side road's mouth, m.
    pub swerve_window_m: f64,
    /// A swerve larger than this counts toward the swerve rate, m.
    pub swerve_threshold_m: f64,
    /// Pairs of samples further apart than this are not differentiated, s.
    pub max_pair_gap_s: f64,
    /// An enabled -> disabled edge this soon after the operator's
    /// disengage request is the operator's, not a disengagement, s.
    pub operator_window_s: f64,
}

impl Default for ScoreParams {
    fn default() -> Self {
        Self {
            over_m: 1.0,
            swerve_window_m: 20.0,
            swerve_threshold_m: 0.5,
            max_pair_gap_s: 0.5,
            operator_window_s: 0.5,
        }
    }
}

/// Lateral error statistics, m.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LateralError {
    pub samples: u64,
    pub mae_m: Option<f64>,
    pub rmse_m: Option<f64>,
    pub max_m: Option<f64>,
    /// Share of samples over `over_m`.
    pub over_share: Option<f64>,
}

/// One side road's swerve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Swerve {
    pub leg: usize,
    pub side_road: usize,
    pub side: &'static str,
    pub s_m: f64,
    /// Largest offset toward the side road (negative: always away), m;
    /// `None` without autonomous samples in the window.
    pub swerve_m: Option<f64>,
}

/// Percentiles in ms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LatencyMs {
    pub count: u64,
    pub p50: Option<f64>,
    pub p99: Option<f64>,
    pub max: Option<f64>,
}

/// The metrics of one direction or of the whole run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    pub distance_m: f64,
    pub autonomous_distance_m: f64,
    pub autonomous_share: Option<f64>,
    pub time_s: f64,
    pub autonomous_time_s: f64,
    pub interventions: u64,
    pub interventions_by_cause: BTreeMap<String, u64>,
    pub interventions_per_km: Option<f64>,
    pub km_per_intervention: Option<f64>,
    pub takeovers: u64,
    pub disengagements: u64,
    pub crashes: u64,
    pub crashes_per_km: Option<f64>,
    pub w_cmd_deg_s: Option<f64>,
    pub w_eff_deg_s: Option<f64>,
    pub w_expert_deg_s: Option<f64>,
    pub lateral: LateralError,
    pub cmd_vs_expert_mae_deg: Option<f64>,
    pub commands: u64,
    pub swerves: Vec<Swerve>,
    /// Share of side roads with a swerve over the threshold.
    pub swerve_rate: Option<f64>,
    pub latency_ms: LatencyMs,
}

/// The run's scores.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Scores {
    pub total: Metrics,
    pub by_direction: BTreeMap<&'static str, Metrics>,
}

#[derive(Default)]
struct Acc {
    m: Metrics,
    w_cmd: (f64, u64),
    w_eff: (f64, u64),
    w_exp: (f64, u64),
    lat: (f64, f64, f64, u64, u64),
    mae_cmd: (f64, u64),
    lat_ms: Vec<f64>,
}

fn push_w(acc: &mut (f64, u64), t0: u64, a0: f64, t1: u64, a1: f64, max_gap_s: f64) {
    if t1 <= t0 {
        return;
    }
    let dt = (t1 - t0) as f64 * 1e-9;
    if dt > max_gap_s || !a0.is_finite() || !a1.is_finite() {
        return;
    }
    let d = (a1 - a0).to_degrees() / dt;
    acc.0 += d * d;
    acc.1 += 1;
}

fn w_of(acc: (f64, u64)) -> Option<f64> {
    (acc.1 > 0).then(|| (acc.0 / acc.1 as f64).sqrt())
}

fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted.get(i.min(sorted.len() - 1)).copied()
}

/// Scores `rec` (see the module documentation).
pub fn score(rec: &RunRecord, p: &ScoreParams) -> Scores {
    let dir_of_leg = |leg: usize| -> Direction {
        rec.legs
            .get(leg)
            .map_or(Direction::Forward, |l| l.direction)
    };
    let mut accs: BTreeMap<&'static str, Acc> = BTreeMap::new();
    let mut total = Acc::default();
    let key = |leg: usize| dir_of_leg(leg).as_str();
    // leg of a time, from the leg starts
    let mut starts: Vec<(u64, usize)> = rec
        .events
        .iter()
        .filter_map(|e| match e {
            RunEvent::LegStart { t_ns, leg, .. } => Some((*t_ns, *leg)),
            _ => None,
        })
        .collect();
    starts.sort();
    let leg_at = |t: u64| -> usize {
        let i = starts.partition_point(|&(ts, _)| ts <= t);
        if i == 0 {
            0
        } else {
            starts[i - 1].1
        }
    };
    let mut each = |leg: usize, f: &mut dyn FnMut(&mut Acc)| {
        f(&mut total);
        f(accs.entry(key(leg)).or_default());
    };

    // distance and time
    let s = &rec.samples;
    for w in s.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a.leg != b.leg {
            continue;
        }
        let d = (b.odometer_m - a.odometer_m).max(0.0);
        let dt = b.t_ns.saturating_sub(a.t_ns) as f64 * 1e-9;
        each(a.leg, &mut |acc| {
            acc.m.distance_m += d;
            acc.m.time_s += dt;
            if a.autonomous {
                acc.m.autonomous_distance_m += d;
                acc.m.autonomous_time_s += dt;
            }
        });
    }
    // lateral error
    for x in s.iter().filter(|x| x.autonomous) {
        let e = x.offset_m.abs();
        each(x.leg, &mut |acc| {
            acc.lat.0 += e;
            acc.lat.1 += e * e;
            acc.lat.2 = acc.lat.2.max(e);
            acc.lat.3 += 1;
            if e > p.over_m {
                acc.lat.4 += 1;
            }
        });
    }
    // commands: W_cmd, W_expert, MAE against the expert
    let frame_sample = |frame: Option<u64>| {
        frame.and_then(|f| {
            let i = s.partition_point(|x| x.frame < f);
            s.get(i).filter(|x| x.frame == f)
        })
    };
    let cmds = &rec.commands;
    for (i, c) in cmds.iter().enumerate() {
        let smp = frame_sample(c.frame);
        let leg = smp.map_or_else(|| leg_at(c.t_ns), |x| x.leg);
        each(leg, &mut |acc| acc.m.commands += 1);
        if !c.engaged {
            continue;
        }
        if let Some(x) = smp {
            let e = (c.setpoint_rad - x.expert_steer_rad).abs().to_degrees();
            each(leg, &mut |acc| {
                acc.mae_cmd.0 += e;
                acc.mae_cmd.1 += 1;
            });
        }
        let Some(prev) = i.checked_sub(1).map(|j| &cmds[j]) else {
            continue;
        };
        if !prev.engaged {
            continue;
        }
        let gap = p.max_pair_gap_s;
        each(leg, &mut |acc| {
            push_w(
                &mut acc.w_cmd,
                prev.t_ns,
                prev.setpoint_rad,
                c.t_ns,
                c.setpoint_rad,
                gap,
            );
        });
        if let (Some(a), Some(b)) = (frame_sample(prev.frame), smp) {
            if a.leg == b.leg {
                each(leg, &mut |acc| {
                    push_w(
                        &mut acc.w_exp,
                        prev.t_ns,
                        a.expert_steer_rad,
                        c.t_ns,
                        b.expert_steer_rad,
                        gap,
                    )
                });
            }
        }
    }
    // W_eff from the steering reports
    for w in rec.reports.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if !(a.enabled && b.enabled) {
            continue;
        }
        let leg = leg_at(a.t_ns);
        if leg != leg_at(b.t_ns) {
            continue;
        }
        each(leg, &mut |acc| {
            push_w(
                &mut acc.w_eff,
                a.t_ns,
                a.wheel_rad,
                b.t_ns,
                b.wheel_rad,
                0.2,
            )
        });
    }
    // events
    let op_window = (p.operator_window_s * 1e9) as u64;
    let mut last_operator_off: Option<u64> = None;
    for e in &rec.events {
        match e {
            RunEvent::EngageRequest {
                t_ns,
                engage: false,
            } => last_operator_off = Some(*t_ns),
            RunEvent::Intervention { t_ns, cause, .. } => {
                let leg = leg_at(*t_ns);
                each(leg, &mut |acc| {
                    acc.m.interventions += 1;
                    *acc.m
                        .interventions_by_cause
                        .entry(cause.clone())
                        .or_default() += 1;
                });
            }
            RunEvent::Takeover { leg, .. } => each(*leg, &mut |acc| acc.m.takeovers += 1),
            RunEvent::Crash { leg, .. } => each(*leg, &mut |acc| acc.m.crashes += 1),
            RunEvent::SteeringEnabled {
                t_ns,
                leg,
                enabled: false,
                ..
            } => {
                let operator =
                    last_operator_off.is_some_and(|t| *t_ns >= t && *t_ns - t <= op_window);
                if !operator {
                    each(*leg, &mut |acc| acc.m.disengagements += 1);
                }
            }
            _ => {}
        }
    }
    // side roads
    for (leg, info) in rec.legs.iter().enumerate() {
        for sr in &info.side_roads {
            let mut best: Option<f64> = None;
            for x in s.iter().filter(|x| x.leg == leg && x.autonomous) {
                if (x.s_m - sr.s_m).abs() <= p.swerve_window_m {
                    let toward = x.offset_m * sr.side.sign();
                    best = Some(best.map_or(toward, |b: f64| b.max(toward)));
                }
            }
            let sw = Swerve {
                leg,
                side_road: sr.index,
                side: sr.side.as_str(),
                s_m: sr.s_m,
                swerve_m: best,
            };
            each(leg, &mut |acc| acc.m.swerves.push(sw));
        }
    }
    // latency
    for l in &rec.latency {
        let ms = l.bus_ns.saturating_sub(l.capture_ns) as f64 * 1e-6;
        let leg = leg_at(l.capture_ns);
        each(leg, &mut |acc| acc.lat_ms.push(ms));
    }
    let finish = |mut a: Acc| -> Metrics {
        let m = &mut a.m;
        let km = m.autonomous_distance_m / 1000.0;
        m.autonomous_share = (m.distance_m > 0.0).then(|| m.autonomous_distance_m / m.distance_m);
        m.interventions_per_km = (km > 0.0).then(|| m.interventions as f64 / km);
        m.km_per_intervention = (m.interventions > 0).then(|| km / m.interventions as f64);
        m.crashes_per_km = (km > 0.0).then(|| m.crashes as f64 / km);
        m.w_cmd_deg_s = w_of(a.w_cmd);
        m.w_eff_deg_s = w_of(a.w_eff);
        m.w_expert_deg_s = w_of(a.w_exp);
        let (sa, ss, mx, n, over) = a.lat;
        m.lateral = LateralError {
            samples: n,
            mae_m: (n > 0).then(|| sa / n as f64),
            rmse_m: (n > 0).then(|| (ss / n as f64).sqrt()),
            max_m: (n > 0).then_some(mx),
            over_share: (n > 0).then(|| over as f64 / n as f64),
        };
        m.cmd_vs_expert_mae_deg = (a.mae_cmd.1 > 0).then(|| a.mae_cmd.0 / a.mae_cmd.1 as f64);
        let judged: Vec<f64> = m.swerves.iter().filter_map(|s| s.swerve_m).collect();
        m.swerve_rate = (!judged.is_empty()).then(|| {
            judged.iter().filter(|&&v| v > p.swerve_threshold_m).count() as f64
                / judged.len() as f64
        });
        a.lat_ms.sort_by(f64::total_cmp);
        m.latency_ms = LatencyMs {
            count: a.lat_ms.len() as u64,
            p50: percentile(&a.lat_ms, 0.5),
            p99: percentile(&a.lat_ms, 0.99),
            max: a.lat_ms.last().copied(),
        };
        a.m
    };
    Scores {
        total: finish(total),
        by_direction: accs.into_iter().map(|(k, a)| (k, finish(a))).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::record::{CommandSample, LegInfo, ReportSample, WorldSample};

    #[test]
    fn whiteness_only_pairs_within_autonomy() {
        let mut rec = RunRecord::default();
        // 10 Hz commands alternating +-0.1 rad while engaged, a gap not engaged
        for i in 0..10u64 {
            rec.commands.push(CommandSample {
                t_ns: i * 100_000_000,
                capture_ns: i * 100_000_000,
                frame: None,
                setpoint_rad: if i % 2 == 0 { 0.1 } else { -0.1 },
                model_rad: 0.0,
                engaged: i != 5,
            });
            rec.reports.push(ReportSample {
                t_ns: i * 33_000_000,
                wheel_rad: i as f64 * 0.033,
                enabled: true,
            });
        }
        let s = score(&rec, &ScoreParams::default());
        // |d| = 0.2 rad / 0.1 s = 2 rad/s on every counted pair
        let w = s.total.w_cmd_deg_s.unwrap();
        assert!((w - 2f64.to_degrees()).abs() < 1e-9, "{w}");
        let we = s.total.w_eff_deg_s.unwrap();
        assert!((we - 1f64.to_degrees()).abs() < 1e-6, "{we}");
    }

    fn sample(t_s: f64, leg: usize, s_m: f64, offset_m: f64, autonomous: bool) -> WorldSample {
        WorldSample {
            t_ns: (t_s * 1e9) as u64,
            frame: (t_s * 30.0).round() as u64,
            leg,
            s_m,
            offset_m,
            heading_err_rad: 0.0,
            x_m: s_m,
            y_m: offset_m,
            yaw_rad: 0.0,
            speed_m_s: 10.0,
            wheel_rad: 0.0,
            autonomous,
            expert_steer_rad: 0.0,
            expert_speed_m_s: 12.5,
            odometer_m: s_m,
        }
    }

    #[test]
    fn distance_interventions_lateral_error_and_swerve() {
        use crate::sim::track::{Side, SideRoad, SideRoadWorld};
        let sr = SideRoad {
            index: 0,
            s_m: 100.0,
            side: Side::Right,
            angle_rad: 1.0,
            world: SideRoadWorld {
                x_m: 100.0,
                y_m: 0.0,
                heading_rad: -1.0,
                width_m: 4.0,
                length_m: 50.0,
            },
        };
        let mut rec = RunRecord {
            legs: vec![LegInfo {
                direction: Direction::Forward,
                lap: 1,
                start_s_m: 0.0,
                end_s_m: 200.0,
                side_roads: vec![sr],
            }],
            ..RunRecord::default()
        };
        rec.events.push(RunEvent::LegStart {
            t_ns: 0,
            leg: 0,
            direction: Direction::Forward,
            lap: 1,
            s_m: 0.0,
        });
        // 200 m at 10 m/s, 30 Hz; manual from 12 s to 15 s; 0.6 m to the
        // right near the side road, 1.5 m to the left at 16 s
        for i in 0..600 {
            let t = i as f64 / 30.0;
            let s_m = 10.0 * t;
            let off = if (95.0..=105.0).contains(&s_m) {
                -0.6
            } else if (16.0..16.5).contains(&t) {
                1.5
            } else {
                0.1
            };
            rec.samples
                .push(sample(t, 0, s_m, off, !(12.0..15.0).contains(&t)));
        }
        rec.events.push(RunEvent::Intervention {
            t_ns: 12_000_000_000,
            cause: "steering_override".into(),
            coarse: "steering".into(),
        });
        rec.events.push(RunEvent::SteeringEnabled {
            t_ns: 12_000_000_000,
            leg: 0,
            s_m: 120.0,
            enabled: false,
        });
        // the operator's disengage at the end is not a disengagement
        rec.events.push(RunEvent::EngageRequest {
            t_ns: 19_900_000_000,
            engage: false,
        });
        rec.events.push(RunEvent::SteeringEnabled {
            t_ns: 19_950_000_000,
            leg: 0,
            s_m: 199.5,
            enabled: false,
        });
        let m = score(&rec, &ScoreParams::default()).total;
        let d = 10.0 * 599.0 / 30.0;
        assert!((m.distance_m - d).abs() < 1e-6, "{}", m.distance_m);
        assert!(
            (m.autonomous_distance_m - (d - 30.0)).abs() < 0.5,
            "{}",
            m.autonomous_distance_m
        );
        assert_eq!(m.interventions, 1);
        assert_eq!(m.disengagements, 1);
        let km = m.autonomous_distance_m / 1000.0;
        assert!((m.km_per_intervention.unwrap() - km).abs() < 1e-9);
        // lateral: 15 samples at 1.5 m, 31 at 0.6 m, the rest at 0.1 m
        let lat = m.lateral;
        assert_eq!(lat.max_m, Some(1.5));
        let over = 15.0 / lat.samples as f64;
        assert!((lat.over_share.unwrap() - over).abs() < 1e-9, "{lat:?}");
        // swerve toward the right-hand side road: 0.6 m, over the threshold
        assert_eq!(m.swerves.len(), 1);
        assert!((m.swerves[0].swerve_m.unwrap() - 0.6).abs() < 1e-9);
        assert_eq!(m.swerve_rate, Some(1.0));
        // mirrored: 0.6 m away from it, the 0.1 m elsewhere in the window
        // now toward it
        for x in &mut rec.samples {
            x.offset_m = -x.offset_m;
        }
        let m = score(&rec, &ScoreParams::default()).total;
        assert!((m.swerves[0].swerve_m.unwrap() - 0.1).abs() < 1e-9);
        assert_eq!(m.swerve_rate, Some(0.0));
    }
}
