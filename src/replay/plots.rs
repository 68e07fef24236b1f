//! PNG plots of a replay (plotters into an RGB buffer, PNG by `image`):
//! steering angles over time (model, commanded, ground truth), the
//! distribution over the candidate grid against time for classification,
//! MDN and EBM models (as in the paper's intersection figure), and a
//! histogram of compute latency.
//!
//! Text needs a TrueType font: DejaVu Sans from Debian's `fonts-dejavu-core`
//! (installed by scripts/setup-system.sh) is registered once. Without it the
//! plots are drawn without text (no title, ticks or legend) and a warning
//! is logged once.

use super::report::FrameRecord;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The font file registered as "sans-serif".
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Failure to draw or write a plot.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("drawing plot {what}: {message}")]
    Draw { what: &'static str, message: String },
    #[error("writing PNG {path}: {source}")]
    Png {
        path: PathBuf,
        source: image::ImageError,
    },
    #[error("plot {what}: {message}")]
    Input { what: &'static str, message: String },
}

/// Whether text can be drawn (font registered). Registers on first call.
pub fn text_available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| match std::fs::read(FONT_PATH) {
        Ok(bytes) => {
            // plotters keeps fonts for the whole process: leak once.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            match plotters::style::register_font("sans-serif", FontStyle::Normal, bytes) {
                Ok(()) => true,
                Err(_) => {
                    tracing::warn!(font = FONT_PATH, "font not usable; plots are drawn without text");
                    false
                }
            }
        }
        Err(err) => {
            tracing::warn!(font = FONT_PATH, %err, "font missing (apt install fonts-dejavu-core); plots are drawn without text");
            false
        }
    })
}

const W: u32 = 1200;
const H: u32 = 500;

fn draw_err<E: std::fmt::Display>(what: &'static str) -> impl Fn(E) -> PlotError {
    move |e| PlotError::Draw {
        what,
        message: e.to_string(),
    }
}

fn save_png(path: &Path, buf: &[u8], w: u32, h: u32) -> Result<(), PlotError> {
    image::save_buffer(path, buf, w, h, image::ExtendedColorType::Rgb8).map_err(|source| {
        PlotError::Png {
            path: path.to_path_buf(),
            source,
        }
    })
}

fn secs(t0: u64, t: u64) -> f64 {
    t.saturating_sub(t0) as f64 * 1e-9
}

/// Angles over time in degrees: model (blue), commanded (red), ground truth (black).
pub fn angles_png(path: &Path, records: &[FrameRecord], title: &str) -> Result<(), PlotError> {
    let buf = angles_rgb(records, title, text_available())?;
    save_png(path, &buf, W, H)
}

type Series = Vec<(f64, f64)>;

fn angle_series(records: &[FrameRecord]) -> [Series; 3] {
    let t0 = records.first().map_or(0, |r| r.stamp_ns);
    let pick = |f: fn(&FrameRecord) -> Option<f64>| -> Series {
        records
            .iter()
            .filter_map(|r| {
                f(r).filter(|v| v.is_finite())
                    .map(|v| (secs(t0, r.stamp_ns), v.to_degrees()))
            })
            .collect()
    };
    [
        pick(|r| r.model_angle_rad),
        pick(|r| r.commanded_angle_rad),
        pick(|r| r.ground_truth_rad),
    ]
}

pub(crate) fn angles_rgb(
    records: &[FrameRecord],
    title: &str,
    text: bool,
) -> Result<Vec<u8>, PlotError> {
    let series = angle_series(records);
    let t_max = records
        .last()
        .zip(records.first())
        .map_or(1.0, |(b, a)| secs(a.stamp_ns, b.stamp_ns))
        .max(1e-3);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, v) in series.iter().flatten() {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() {
        (lo, hi) = (-10.0, 10.0);
    }
    let pad = ((hi - lo) * 0.08).max(1.0);
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err("angles"))?;
        let mut b = ChartBuilder::on(&root);
        b.margin(12);
        if text {
            b.caption(title, ("sans-serif", 22))
                .x_label_area_size(40)
                .y_label_area_size(60);
        }
        let mut chart = b
            .build_cartesian_2d(0.0..t_max, (lo - pad)..(hi + pad))
            .map_err(draw_err("angles"))?;
        if text {
            chart
                .configure_mesh()
                .x_desc("time [s]")
                .y_desc("steering-wheel angle [deg], + = left")
                .draw()
                .map_err(draw_err("angles"))?;
        }
        let styles = [
            ("model", BLUE.stroke_width(2)),
            ("commanded", RED.stroke_width(2)),
            ("ground truth", BLACK.stroke_width(2)),
        ];
        for (s, (name, style)) in series.iter().zip(styles) {
            if s.is_empty() {
                continue;
            }
            let drawn = chart
                .draw_series(LineSeries::new(s.iter().copied(), style))
                .map_err(draw_err("angles"))?;
            if text {
                drawn
                    .label(name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(draw_err("angles"))?;
        }
        root.present().map_err(draw_err("angles"))?;
    }
    Ok(buf)
}

/// What the per-candidate values of a grid model are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridValue {
    /// Probabilities or logits/densities: higher = more likely (classification, MDN).
    Probability,
    /// Energies: lower = more likely (EBM).
    Energy,
}

/// Heat map of the model's values over the candidate grid against time.
/// `series`: (stamp ns, one value per candidate, candidates evenly spaced
/// from `grid_min_rad` to `grid_max_rad`); each column is normalised to
/// 0..1 (energies inverted so bright = likely). `truth` (stamp, rad) and
/// `commanded` are drawn over it as lines. The angle axis is shown in
/// degrees over `view_rad` (e.g. +-1.5 rad) rather than the full grid.
pub fn grid_heatmap_png(
    path: &Path,
    series: &[(u64, Vec<f32>)],
    grid: (f64, f64),
    kind: GridValue,
    view_rad: (f64, f64),
    truth: &[(u64, f64)],
    title: &str,
) -> Result<(), PlotError> {
    let buf = grid_heatmap_rgb(series, grid, kind, view_rad, truth, title, text_available())?;
    save_png(path, &buf, W, H)
}

fn colormap(x: f32) -> RGBColor {
    // viridis-like: dark blue -> teal -> green -> yellow
    const STOPS: [(f32, [f32; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let x = if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut i = 0;
    while i + 2 < STOPS.len() && x > STOPS[i + 1].0 {
        i += 1;
    }
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let t = (x - a.0) / (b.0 - a.0);
    let c = |k: usize| (a.1[k] + (b.1[k] - a.1[k]) * t).round() as u8;
    RGBColor(c(0), c(1), c(2))
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn grid_heatmap_rgb(
    series: &[(u64, Vec<f32>)],
    grid: (f64, f64),
    kind: GridValue,
    view_rad: (f64, f64),
    truth: &[(u64, f64)],
    title: &str,
    text: bool,
) -> Result<Vec<u8>, PlotError> {
    let what = "grid heat map";
    let n = series.first().map_or(0, |s| s.1.len());
    if n < 2 || series.iter().any(|s| s.1.len() != n) {
        return Err(PlotError::Input {
            what,
            message: format!(
                "need at least 2 candidates and the same count in every row (first row has {n})"
            ),
        });
    }
    let (g0, g1) = grid;
    let step = (g1 - g0) / (n - 1) as f64;
    let t0 = series[0].0;
    let t_end = secs(t0, series[series.len() - 1].0);
    // each column lasts until the next stamp (the last one a median step)
    let dt_last = if series.len() > 1 {
        t_end / (series.len() - 1) as f64
    } else {
        0.1
    };
    let t_max = (t_end + dt_last).max(1e-3);
    let (v0, v1) = (view_rad.0.to_degrees(), view_rad.1.to_degrees());
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err(what))?;
        let mut b = ChartBuilder::on(&root);
        b.margin(12);
        if text {
            b.caption(title, ("sans-serif", 22))
                .x_label_area_size(40)
                .y_label_area_size(60);
        }
        let mut chart = b
            .build_cartesian_2d(0.0..t_max, v0..v1)
            .map_err(draw_err(what))?;
        let mut cells = Vec::new();
        for (k, (stamp, vals)) in series.iter().enumerate() {
            let x0 = secs(t0, *stamp);
            let x1 = series.get(k + 1).map_or(x0 + dt_last, |s| secs(t0, s.0));
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for &v in vals.iter().filter(|v| v.is_finite()) {
                lo = lo.min(v);
                hi = hi.max(v);
            }
            let span = (hi - lo).max(1e-12);
            for (i, &v) in vals.iter().enumerate() {
                let a = (g0 + step * (i as f64 - 0.5)).to_degrees();
                let bnd = (g0 + step * (i as f64 + 0.5)).to_degrees();
                if bnd < v0 || a > v1 {
                    continue;
                }
                let norm = (v - lo) / span;
                let x = match kind {
                    GridValue::Probability => norm,
                    GridValue::Energy => 1.0 - norm,
                };
                cells.push(Rectangle::new(
                    [(x0, a.max(v0)), (x1, bnd.min(v1))],
                    colormap(x).filled(),
                ));
            }
        }
        chart.draw_series(cells).map_err(draw_err(what))?;
        if text {
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc("time [s]")
                .y_desc("steering-wheel angle [deg]")
                .draw()
                .map_err(draw_err(what))?;
        }
        if !truth.is_empty() {
            let line = truth.iter().map(|&(t, a)| (secs(t0, t), a.to_degrees()));
            let s = chart
                .draw_series(LineSeries::new(line, RED.stroke_width(2)))
                .map_err(draw_err(what))?;
            if text {
                s.label("ground truth").legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2))
                });
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .draw()
                    .map_err(draw_err(what))?;
            }
        }
        root.present().map_err(draw_err(what))?;
    }
    Ok(buf)
}

/// Histogram of compute latency (ms) with 1 ms bins (finer when the range is small).
pub fn latency_histogram_png(
    path: &Path,
    compute_ns: &[u64],
    title: &str,
) -> Result<(), PlotError> {
    let buf = latency_rgb(compute_ns, title, text_available())?;
    save_png(path, &buf, W, H)
}

pub(crate) fn latency_rgb(
    compute_ns: &[u64],
    title: &str,
    text: bool,
) -> Result<Vec<u8>, PlotError> {
    let what = "latency histogram";
    let ms: Vec<f64> = compute_ns.iter().map(|&n| n as f64 * 1e-6).collect();
    let max = ms.iter().copied().fold(0.0, f64::max).max(1e-3);
    let bin = if max > 60.0 {
        (max / 60.0).ceil()
    } else if max > 6.0 {
        1.0
    } else {
        0.1
    };
    let nb = ((max / bin).floor() as usize) + 1;
    let mut counts = vec![0u64; nb];
    for v in &ms {
        counts[((v / bin).floor() as usize).min(nb - 1)] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(0).max(1);
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err(what))?;
        let mut b = ChartBuilder::on(&root);
        b.margin(12);
        if text {
            b.caption(title, ("sans-serif", 22))
                .x_label_area_size(40)
                .y_label_area_size(60);
        }
        let mut chart = b
            .build_cartesian_2d(0.0..(nb as f64 * bin), 0.0..(top as f64 * 1.1))
            .map_err(draw_err(what))?;
        if text {
            chart
                .configure_mesh()
                .x_desc("compute time per frame [ms]")
                .y_desc("frames")
                .draw()
                .map_err(draw_err(what))?;
        }
        let bars = counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(i, &c)| {
                let x0 = i as f64 * bin;
                Rectangle::new(
                    [(x0, 0.0), (x0 + bin * 0.9, c as f64)],
                    BLUE.mix(0.7).filled(),
                )
            });
        chart.draw_series(bars).map_err(draw_err(what))?;
        root.present().map_err(draw_err(what))?;
    }
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn px(buf: &[u8], x: u32, y: u32) -> [u8; 3] {
        let i = ((y * W + x) * 3) as usize;
        [buf[i], buf[i + 1], buf[i + 2]]
    }

    fn count(buf: &[u8], f: impl Fn([u8; 3]) -> bool) -> usize {
        buf.chunks_exact(3)
            .filter(|p| f([p[0], p[1], p[2]]))
            .count()
    }

    fn records() -> Vec<FrameRecord> {
        (0..90u64)
            .map(|i| FrameRecord {
                stamp_ns: i * 33_333_333,
                used: true,
                model_angle_rad: Some((i as f64 * 0.1).sin()),
                commanded_angle_rad: Some((i as f64 * 0.1 - 0.2).sin()),
                ground_truth_rad: Some(0.5),
                ..Default::default()
            })
            .collect()
    }

    #[test]
    fn angles_draw_all_three_series_with_and_without_text() {
        for text in [false, true] {
            if text && !text_available() {
                panic!("font {FONT_PATH} missing: apt install fonts-dejavu-core");
            }
            let buf = angles_rgb(&records(), "angles", text).unwrap();
            assert!(count(&buf, |p| p == [0, 0, 255]) > 500, "blue model line");
            assert!(count(&buf, |p| p == [255, 0, 0]) > 500, "red command line");
            assert!(count(&buf, |p| p == [0, 0, 0]) > 500, "black truth line");
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("angles.png");
        angles_png(&path, &records(), "angles").unwrap();
        let img = image::open(&path).unwrap();
        assert_eq!((img.width(), img.height()), (W, H));
    }

    #[test]
    fn heatmap_is_bright_where_the_distribution_peaks() {
        // 64 candidates over -1..1 rad; probability peaked at +0.5 rad for
        // the first half of the time and at -0.5 rad afterwards
        let grid: Vec<f64> = (0..64).map(|i| -1.0 + 2.0 * i as f64 / 63.0).collect();
        let series: Vec<(u64, Vec<f32>)> = (0..40u64)
            .map(|k| {
                let peak = if k < 20 { 0.5 } else { -0.5 };
                let v = grid
                    .iter()
                    .map(|g| (-((g - peak) / 0.1).powi(2)).exp() as f32)
                    .collect();
                (k * 100_000_000, v)
            })
            .collect();
        let buf = grid_heatmap_rgb(
            &series,
            (-1.0, 1.0),
            GridValue::Probability,
            (-1.0, 1.0),
            &[],
            "",
            false,
        )
        .unwrap();
        // no text: the plot spans the margins; y = +0.5 rad is at 1/4 height
        let plot_h = H - 24;
        let y_up = 12 + plot_h / 4;
        let y_down = 12 + 3 * plot_h / 4;
        let (x_early, x_late) = (12 + (W - 24) / 4, 12 + 3 * (W - 24) / 4);
        let bright = |p: [u8; 3]| p[0] > 200 && p[1] > 200;
        assert!(
            bright(px(&buf, x_early, y_up)),
            "{:?}",
            px(&buf, x_early, y_up)
        );
        assert!(!bright(px(&buf, x_early, y_down)));
        assert!(bright(px(&buf, x_late, y_down)));
        // energies: low energy = bright
        let energies: Vec<(u64, Vec<f32>)> = series
            .iter()
            .map(|(t, v)| (*t, v.iter().map(|x| -x).collect()))
            .collect();
        let e = grid_heatmap_rgb(
            &energies,
            (-1.0, 1.0),
            GridValue::Energy,
            (-1.0, 1.0),
            &[],
            "",
            false,
        )
        .unwrap();
        assert_eq!(e, buf);
        assert!(grid_heatmap_rgb(
            &[(0, vec![1.0])],
            (-1.0, 1.0),
            GridValue::Energy,
            (-1.0, 1.0),
            &[],
            "",
            false
        )
        .is_err());
    }

    #[test]
    fn latency_histogram_has_bars() {
        let ns: Vec<u64> = (0..100).map(|i| 4_000_000 + (i % 7) * 1_000_000).collect();
        let buf = latency_rgb(&ns, "latency", false).unwrap();
        assert!(count(&buf, |p| p[2] > 150 && p[0] < 120) > 2000);
        let dir = tempfile::tempdir().unwrap();
        latency_histogram_png(&dir.path().join("lat.png"), &ns, "latency").unwrap();
    }
}
