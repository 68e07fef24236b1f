//! PNG plots of a HIL run (plotters into an RGB buffer, PNG by `image`):
//!
//! - `track_map.png`: the expert line of each leg, the driven path
//!   (autonomous blue, manual orange), every intervention (red cross),
//!   crash (black circle) and side road (green);
//! - `offset.png`: lateral offset from the expert line over the distance
//!   driven, with the takeover and crash thresholds;
//! - `steering.png`: the commanded and the measured (effective) angle
//!   over time, as front-wheel angles (steering-wheel angle / 14.7), with
//!   the expert's.
//!
//! Text needs DejaVu Sans (`replay::plots::text_available`).

use super::setup::Prepared;
use crate::replay::plots::text_available;
use crate::sim::record::{RunEvent, RunRecord, WorldSample};
use crate::sim::track::STEERING_RATIO;
use anyhow::{anyhow, Result};
use plotters::prelude::*;
use std::path::Path;

fn err<E: std::fmt::Display>(what: &'static str) -> impl Fn(E) -> anyhow::Error {
    move |e| anyhow!("plot {what}: {e}")
}

fn save(path: &Path, buf: &[u8], w: u32, h: u32) -> Result<()> {
    image::save_buffer(path, buf, w, h, image::ExtendedColorType::Rgb8)
        .map_err(|e| anyhow!("writing {}: {e}", path.display()))
}

/// The sample nearest in time to `t_ns`.
fn sample_at(s: &[WorldSample], t_ns: u64) -> Option<&WorldSample> {
    let i = s.partition_point(|x| x.t_ns < t_ns);
    match (i.checked_sub(1).and_then(|j| s.get(j)), s.get(i)) {
        (Some(a), Some(b)) => Some(if t_ns - a.t_ns <= b.t_ns - t_ns { a } else { b }),
        (a, b) => a.or(b),
    }
}

/// Writes the three plots into `dir`.
pub fn write_plots(dir: &Path, prep: &Prepared, rec: &RunRecord, model: &str) -> Result<()> {
    let text = text_available();
    track_map(&dir.join("track_map.png"), prep, rec, model, text)?;
    offset_plot(&dir.join("offset.png"), prep, rec, model, text)?;
    steering_plot(&dir.join("steering.png"), rec, model, text)?;
    Ok(())
}

fn track_map(path: &Path, prep: &Prepared, rec: &RunRecord, model: &str, text: bool) -> Result<()> {
    let (w, h) = (1100u32, 1000u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (t, _) in &prep.legs {
        let line = t.expert();
        let mut s = t.start_s_m();
        while s <= t.end_s_m() {
            let p = line.at(s);
            (x0, x1, y0, y1) = (x0.min(p.x_m), x1.max(p.x_m), y0.min(p.y_m), y1.max(p.y_m));
            s += 2.0;
        }
    }
    if !(x0.is_finite() && x1 > x0) {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    // equal scale on both axes
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let half = 0.5 * (x1 - x0).max(y1 - y0) * 1.06 + 10.0;
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err("track map"))?;
        let mut b = ChartBuilder::on(&root);
        b.margin(14);
        if text {
            b.caption(
                format!("{} - {model}: driven path", prep.road.name),
                ("sans-serif", 22),
            )
            .x_label_area_size(40)
            .y_label_area_size(60);
        }
        let mut chart = b
            .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
            .map_err(err("track map"))?;
        if text {
            chart
                .configure_mesh()
                .x_desc("x [m]")
                .y_desc("y [m]")
                .draw()
                .map_err(err("track map"))?;
        }
        let grey = RGBColor(170, 170, 170);
        for (t, _) in &prep.legs {
            let line = t.expert();
            let pts: Vec<(f64, f64)> = line
                .points()
                .iter()
                .filter(|p| p.s_m >= t.start_s_m() && p.s_m <= t.end_s_m())
                .step_by(4)
                .map(|p| (p.x_m, p.y_m))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, grey.stroke_width(5)))
                .map_err(err("track map"))?;
        }
        for sr in prep.road.side_roads() {
            let (s, c) = sr.heading_rad.sin_cos();
            let l = sr.length_m.min(60.0);
            chart
                .draw_series(LineSeries::new(
                    [(sr.x_m, sr.y_m), (sr.x_m + l * c, sr.y_m + l * s)],
                    GREEN.stroke_width(4),
                ))
                .map_err(err("track map"))?;
        }
        // driven path in runs of one mode
        let orange = RGBColor(240, 140, 0);
        let mut run: Vec<(f64, f64)> = Vec::new();
        let mut mode = None;
        let mut flush = |run: &mut Vec<(f64, f64)>, auto: bool| -> Result<()> {
            if run.len() > 1 {
                let color = if auto { BLUE } else { orange };
                chart
                    .draw_series(LineSeries::new(run.iter().copied(), color.stroke_width(2)))
                    .map_err(err("track map"))?;
            }
            run.clear();
            Ok(())
        };
        let mut last_leg = None;
        for x in &rec.samples {
            let m = Some(x.autonomous);
            if mode != m || last_leg != Some(x.leg) {
                if let Some(a) = mode {
                    let keep = run.last().copied();
                    flush(&mut run, a)?;
                    if last_leg == Some(x.leg) {
                        run.extend(keep);
                    }
                }
                mode = m;
                last_leg = Some(x.leg);
            }
            run.push((x.x_m, x.y_m));
        }
        if let Some(a) = mode {
            flush(&mut run, a)?;
        }
        let mut crosses = Vec::new();
        let mut circles = Vec::new();
        for e in &rec.events {
            match e {
                RunEvent::Intervention { t_ns, .. } => {
                    if let Some(x) = sample_at(&rec.samples, *t_ns) {
                        crosses.push((x.x_m, x.y_m));
                    }
                }
                RunEvent::Crash { t_ns, .. } => {
                    if let Some(x) = sample_at(&rec.samples, *t_ns) {
                        circles.push((x.x_m, x.y_m));
                    }
                }
                _ => {}
            }
        }
        chart
            .draw_series(
                crosses
                    .iter()
                    .map(|&p| Cross::new(p, 9, RED.stroke_width(3))),
            )
            .map_err(err("track map"))?;
        chart
            .draw_series(
                circles
                    .iter()
                    .map(|&p| Circle::new(p, 8, BLACK.stroke_width(3))),
            )
            .map_err(err("track map"))?;
        if text {
            let legend = [
                ("expert line", grey),
                ("autonomous", BLUE),
                ("manual (safety driver)", orange),
                ("intervention", RED),
                ("crash (VISTA)", BLACK),
                ("side road", GREEN),
            ];
            for (i, (name, color)) in legend.iter().enumerate() {
                let y = 60 + 24 * i as i32;
                root.draw(&Rectangle::new([(80, y - 6), (100, y + 6)], color.filled()))
                    .map_err(err("track map"))?;
                root.draw(&Text::new(*name, (108, y - 9), ("sans-serif", 18)))
                    .map_err(err("track map"))?;
            }
        }
        root.present().map_err(err("track map"))?;
    }
    save(path, &buf, w, h)
}

fn offset_plot(
    path: &Path,
    prep: &Prepared,
    rec: &RunRecord,
    model: &str,
    text: bool,
) -> Result<()> {
    let (w, h) = (1200u32, 500u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    let d0 = rec.samples.first().map_or(0.0, |x| x.odometer_m);
    let d1 = rec
        .samples
        .last()
        .map_or(1.0, |x| x.odometer_m)
        .max(d0 + 1.0);
    let lim = rec
        .samples
        .iter()
        .fold(2.5f64, |m, x| m.max(x.offset_m.abs() * 1.1))
        .min(10.0);
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err("offset"))?;
        let mut b = ChartBuilder::on(&root);
        b.margin(12);
        if text {
            b.caption(
                format!("{model}: lateral offset from the expert line"),
                ("sans-serif", 22),
            )
            .x_label_area_size(40)
            .y_label_area_size(60);
        }
        let mut chart = b
            .build_cartesian_2d((d0 / 1000.0)..(d1 / 1000.0), -lim..lim)
            .map_err(err("offset"))?;
        if text {
            chart
                .configure_mesh()
                .x_desc("distance driven [km]")
                .y_desc("offset [m], + = left")
                .draw()
                .map_err(err("offset"))?;
        }
        let take = prep.scenario.driver.takeover_offset_m;
        let crash = prep.scenario.vista.crash_offset_m;
        for (v, color) in [(take, RGBColor(240, 140, 0)), (crash, BLACK)] {
            for sgn in [-1.0, 1.0] {
                chart
                    .draw_series(LineSeries::new(
                        [(d0 / 1000.0, sgn * v), (d1 / 1000.0, sgn * v)],
                        color.stroke_width(1),
                    ))
                    .map_err(err("offset"))?;
            }
        }
        let mut leg = None;
        let mut run: Vec<(f64, f64)> = Vec::new();
        for x in &rec.samples {
            if leg != Some(x.leg) {
                if run.len() > 1 {
                    chart
                        .draw_series(LineSeries::new(run.drain(..), BLUE.stroke_width(2)))
                        .map_err(err("offset"))?;
                }
                run.clear();
                leg = Some(x.leg);
            }
            run.push((x.odometer_m / 1000.0, x.offset_m.clamp(-lim, lim)));
        }
        if run.len() > 1 {
            chart
                .draw_series(LineSeries::new(run, BLUE.stroke_width(2)))
                .map_err(err("offset"))?;
        }
        let marks: Vec<(f64, f64)> = rec
            .events
            .iter()
            .filter_map(|e| match e {
                RunEvent::Intervention { t_ns, .. } | RunEvent::Crash { t_ns, .. } => {
                    sample_at(&rec.samples, *t_ns)
                        .map(|x| (x.odometer_m / 1000.0, x.offset_m.clamp(-lim, lim)))
                }
                _ => None,
            })
            .collect();
        chart
            .draw_series(marks.iter().map(|&p| Cross::new(p, 8, RED.stroke_width(3))))
            .map_err(err("offset"))?;
        root.present().map_err(err("offset"))?;
    }
    save(path, &buf, w, h)
}

fn steering_plot(path: &Path, rec: &RunRecord, model: &str, text: bool) -> Result<()> {
    let (w, h) = (1200u32, 500u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    let t0 = rec.start_ns;
    let secs = |t: u64| t.saturating_sub(t0) as f64 * 1e-9;
    let fw = |wheel: f64| (wheel / STEERING_RATIO).to_degrees();
    // the commands while engaged, one line per engaged stretch
    let mut cmd: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for c in &rec.commands {
        if c.engaged {
            if let Some(seg) = cmd.last_mut() {
                seg.push((secs(c.t_ns), fw(c.setpoint_rad)));
            }
        } else if cmd.last().is_some_and(|s| !s.is_empty()) {
            cmd.push(Vec::new());
        }
    }
    cmd.retain(|s| !s.is_empty());
    let eff: Vec<(f64, f64)> = rec
        .reports
        .iter()
        .map(|r| (secs(r.t_ns), fw(r.wheel_rad)))
        .collect();
    let exp: Vec<(f64, f64)> = rec
        .samples
        .iter()
        .map(|x| (secs(x.t_ns), fw(x.expert_steer_rad)))
        .collect();
    let t_max = secs(rec.end_ns).max(1.0);
    let (mut lo, mut hi) = (-5.0f64, 5.0f64);
    for (_, v) in cmd.iter().flatten().chain(&eff).chain(&exp) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    let (lo, hi) = (lo.max(-45.0) - 1.0, hi.min(45.0) + 1.0);
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err("steering"))?;
        let mut b = ChartBuilder::on(&root);
        b.margin(12);
        if text {
            b.caption(
                format!("{model}: commanded vs front-wheel angle"),
                ("sans-serif", 22),
            )
            .x_label_area_size(40)
            .y_label_area_size(60);
        }
        let mut chart = b
            .build_cartesian_2d(0.0..t_max, lo..hi)
            .map_err(err("steering"))?;
        if text {
            chart
                .configure_mesh()
                .x_desc("time [s]")
                .y_desc("front-wheel angle [deg], + = left")
                .draw()
                .map_err(err("steering"))?;
        }
        let series = [
            ("expert", vec![exp], BLACK.stroke_width(1)),
            (
                "front wheels (STEERING_RPT)",
                vec![eff],
                BLUE.stroke_width(2),
            ),
            ("commanded (engaged)", cmd, RED.stroke_width(1)),
        ];
        for (name, segments, style) in series {
            for (i, s) in segments.into_iter().filter(|s| !s.is_empty()).enumerate() {
                let drawn = chart
                    .draw_series(LineSeries::new(s, style))
                    .map_err(err("steering"))?;
                if text && i == 0 {
                    drawn
                        .label(name)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                }
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(err("steering"))?;
        }
        root.present().map_err(err("steering"))?;
    }
    save(path, &buf, w, h)
}
