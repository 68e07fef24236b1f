//! The procedural road renderer: sky with clouds, a tree line on the
//! horizon, grass, a two-lane asphalt road with perspective lane markings
//! (solid edges, dashed centre line), optional tree shadows, haze, a car
//! hood, lens vignetting and sensor noise. Pure and deterministic: the same
//! [`Style`] and [`RoadScene`] give the same bytes.
//!
//! Work is per image row: with a pitched pinhole camera over flat ground a
//! row sees one forward distance, so the road geometry (lane centre, road
//! direction, arc length, texture level of detail) is evaluated once per row
//! and each pixel does a few multiply-adds and texture lookups. Markings and
//! road edges are anti-aliased analytically (pixel footprint coverage across
//! and along the road). What does not change between frames (hood, its
//! coverage, vignetting, per-column azimuths, sky colours) is computed once
//! in [`Renderer::new`].

use super::camera::CameraModel;
use super::noise::{hash64, round_u8, unit_f32, NoiseTile};
use super::road::{CentreLine, RoadScene};

/// The look of a drive: everything that is fixed for a whole sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Style {
    /// Seed of all world textures (clouds, trees, grass, asphalt, shadows).
    pub seed: u64,
    /// Local solar time in hours (6..20): exposure, warmth, sky colour.
    pub time_of_day_h: f32,
    /// Amount of tree shadows across the road, 0 (none) .. 1.
    pub shadows: f32,
    /// Standard deviation of per-pixel sensor noise in 8-bit levels.
    pub sensor_noise: f32,
}

impl Default for Style {
    fn default() -> Self {
        Self {
            seed: 1,
            time_of_day_h: 13.0,
            shadows: 0.0,
            sensor_noise: 1.0,
        }
    }
}

/// Road layout across the road, m (lateral `l`, positive = left of the
/// centre of the car's lane). Two lanes; the car drives in the right one.
#[derive(Clone, Copy, Debug)]
struct Layout {
    asphalt: (f32, f32),
    gravel: (f32, f32),
    lines: [(f32, f32); 3],
}

impl Layout {
    fn of(look: RoadLook) -> Self {
        match look {
            RoadLook::TwoLaneAsphalt { lane_width_m } => Self::new(lane_width_m as f32),
            RoadLook::Gravel { width_m } => {
                let h = 0.5 * width_m as f32;
                Self {
                    asphalt: (0.0, 0.0),
                    gravel: (-h, h),
                    lines: [(0.0, 0.0); 3],
                }
            }
        }
    }

    fn new(lane_width_m: f32) -> Self {
        let w = lane_width_m;
        let edge_w = 0.15;
        let centre_w = 0.12;
        let right_edge = -0.5 * w + 0.1;
        let left_edge = 1.5 * w - 0.1;
        Self {
            asphalt: (-0.5 * w - 0.3, 1.5 * w + 0.3),
            gravel: (-0.5 * w - 0.9, 1.5 * w + 0.9),
            lines: [
                (right_edge - 0.5 * edge_w, right_edge + 0.5 * edge_w),
                (0.5 * w - 0.5 * centre_w, 0.5 * w + 0.5 * centre_w),
                (left_edge - 0.5 * edge_w, left_edge + 0.5 * edge_w),
            ],
        }
    }
}

/// The road's surface and layout across it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RoadLook {
    /// Two asphalt lanes with solid edge lines and a dashed centre line, a
    /// gravel shoulder; the car drives in the right lane (the centre line
    /// of the view is that lane's centre).
    TwoLaneAsphalt { lane_width_m: f64 },
    /// One gravel road `width_m` wide, no markings; the centre line of the
    /// view is the road's centre.
    Gravel { width_m: f64 },
}

/// A side road in the camera's ground frame: a straight strip from
/// (`forward_m`, `left_m`) along the unit direction (`dir_forward`,
/// `dir_left`), `width_m` wide and `length_m` long.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SideRoadView {
    pub forward_m: f64,
    pub left_m: f64,
    pub dir_forward: f64,
    pub dir_left: f64,
    pub width_m: f64,
    pub length_m: f64,
    /// Gravel (else asphalt, without markings).
    pub gravel: bool,
}

/// Everything the renderer needs for one frame of an arbitrary road: the
/// centre line ahead in the camera's ground frame ([`CentreLine`], e.g.
/// from [`CentreLine::from_path`]), the look, side roads, and what moves
/// textures and the sky.
#[derive(Clone, Debug)]
pub struct RoadView {
    pub centre: CentreLine,
    pub look: RoadLook,
    pub side_roads: Vec<SideRoadView>,
    /// Distance travelled along the road, m: moves dashes and textures.
    pub odometer_m: f64,
    /// Heading of the car in the world, rad: turns the sky and tree line.
    pub yaw_rad: f64,
    /// Sensor-noise seed of this frame.
    pub frame_seed: u64,
}

/// Rows `rows` and columns `cols` of the output frame: only these pixels
/// are rendered, the rest is filled with [`WINDOW_FILL`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Window {
    pub rows: std::ops::Range<usize>,
    pub cols: std::ops::Range<usize>,
}

/// The grey outside a [`Window`].
pub const WINDOW_FILL: u8 = 128;

/// Per-row span of one side road, in columns, and its cross-road coverage.
#[derive(Clone, Copy, Debug, Default)]
struct SideSpan {
    /// Car-frame left coordinate interval covered on this row, m.
    l_lo: f32,
    l_hi: f32,
    gravel: bool,
}

const MAX_SIDE_ROADS: usize = 8;

const DASH_PERIOD_M: f64 = 12.0;
const DASH_ON_M: f64 = 3.0;
const MAX_FORWARD_M: f64 = 600.0;
const AZIMUTH_BINS: usize = 8192;

/// A renderer for one camera and one style; reuse it for every frame.
pub struct Renderer {
    cam: CameraModel,
    style: Style,
    smooth: NoiseTile,
    grain: NoiseTile,
    /// Per column: angle of the column's ray left of the optical axis, rad.
    col_azimuth_rad: Vec<f32>,
    /// Per column / per row vignetting terms: factor = 1 - 0.18 (c + r).
    vig_col: Vec<f32>,
    vig_row: Vec<f32>,
    /// Tree crown height above the horizon in rows at each world azimuth bin.
    crowns_px: Vec<f32>,
    /// First row touched by the hood; hood coverage and colour below it.
    hood_row0: usize,
    hood_alpha: Vec<f32>,
    hood_rgb: Vec<[f32; 3]>,
    /// Sky colour per row (before clouds).
    sky_rgb: Vec<[f32; 3]>,
    exposure: [f32; 3],
    centre: CentreLine,
    /// Output camera (full size) and, when rendering at half size, the
    /// half-size frame that is upscaled into the output.
    out_cam: CameraModel,
    half: Option<HalfRes>,
    /// One row of linear pixel values before the conversion to 8 bits.
    row_f32: Vec<f32>,
}

/// Half-resolution rendering: the frame is rendered at half size and
/// upscaled 2x (bilinear, integer arithmetic).
struct HalfRes {
    buf: Vec<u8>,
    rows: [Vec<u16>; 2],
}

impl Renderer {
    /// A renderer that renders every output pixel.
    pub fn new(cam: CameraModel, style: Style) -> Self {
        Self::build(cam, cam, style, None)
    }

    /// A renderer that renders at half the size of `cam` and upscales 2x
    /// (about 4x faster, softer like a real camera, much smaller JPEGs).
    /// `cam`'s width and height must be even (otherwise renders at full size).
    pub fn half_res(cam: CameraModel, style: Style) -> Self {
        if cam.width_px % 2 != 0 || cam.height_px % 2 != 0 || cam.width_px < 4 || cam.height_px < 4
        {
            return Self::new(cam, style);
        }
        let small = CameraModel::with_size(cam.width_px / 2, cam.height_px / 2);
        let small = CameraModel {
            height_m: cam.height_m,
            ..small
        };
        let half = HalfRes {
            buf: vec![0; small.width_px * small.height_px * 3],
            rows: [vec![0; cam.width_px * 3], vec![0; cam.width_px * 3]],
        };
        Self::build(small, cam, style, Some(half))
    }

    fn build(cam: CameraModel, out_cam: CameraModel, style: Style, half: Option<HalfRes>) -> Self {
        let (w, h) = (cam.width_px, cam.height_px);
        let sy = h as f32 / 1208.0;
        let sx = w as f32 / 1920.0;
        let col_azimuth_rad = (0..w)
            .map(|u| (-((u as f64 + 0.5 - cam.cx_px) / cam.focal_px).atan()) as f32)
            .collect();
        let vig_col = (0..w)
            .map(|u| {
                let d = (u as f32 + 0.5 - w as f32 / 2.0) / (w as f32 / 2.0);
                d * d
            })
            .collect();
        let vig_row = (0..h)
            .map(|v| {
                let d = (v as f32 + 0.5 - h as f32 / 2.0) / (h as f32 / 2.0);
                d * d
            })
            .collect();

        // tree line: two octaves of 1-D value noise over the azimuth
        let crown = |cells: usize, salt: u64| -> Vec<f32> {
            let lattice: Vec<f32> = (0..cells)
                .map(|i| unit_f32(hash64(style.seed ^ salt ^ (i as u64) << 8)))
                .collect();
            (0..AZIMUTH_BINS)
                .map(|b| {
                    let f = b as f32 * cells as f32 / AZIMUTH_BINS as f32;
                    let i = f.floor() as usize % cells;
                    let t = f.fract();
                    let t = t * t * (3.0 - 2.0 * t);
                    lattice[i] + (lattice[(i + 1) % cells] - lattice[i]) * t
                })
                .collect()
        };
        let c1 = crown(220, 0x51);
        let c2 = crown(1400, 0x52);
        let crowns_px = c1
            .iter()
            .zip(&c2)
            .map(|(a, b)| (22.0 + 60.0 * a * a + 22.0 * b) * sy)
            .collect();

        // lighting from the time of day
        let day = (std::f32::consts::PI * (style.time_of_day_h - 6.0) / 14.0)
            .sin()
            .clamp(0.2, 1.0);
        let warm = (1.0 - day) * 0.22;
        let e = 0.6 + 0.45 * day;
        let exposure = [e * (1.0 + warm), e, e * (1.0 - warm)];

        let horizon = cam.horizon_row() as f32;
        let sky_rgb = (0..h)
            .map(|v| {
                let t = ((v as f32 + 0.5) / horizon).clamp(0.0, 1.0);
                let top = [70.0, 120.0, 200.0];
                let low = [200.0, 215.0, 230.0];
                [
                    top[0] + (low[0] - top[0]) * t,
                    top[1] + (low[1] - top[1]) * t,
                    top[2] + (low[2] - top[2]) * t,
                ]
            })
            .collect();

        // hood: a dark body with a curved edge and a soft reflection
        let edge = |u: usize| -> f32 {
            let uf = (u as f32 + 0.5) / sx;
            (990.0 + 0.00009 * (uf - 960.0) * (uf - 960.0)) * sy
        };
        let hood_row0 = ((990.0 * sy).floor() as usize).min(h);
        let mut hood_alpha = Vec::with_capacity((h - hood_row0) * w);
        let mut hood_rgb = Vec::with_capacity((h - hood_row0) * w);
        let tile = NoiseTile::new(style.seed ^ 0x400D, 256, 32);
        for v in hood_row0..h {
            for u in 0..w {
                let e = edge(u);
                let a = (v as f32 + 1.0 - e).clamp(0.0, 1.0);
                let below = (v as f32 + 0.5 - e) / sy;
                let refl = (-((below - 40.0) / 30.0).powi(2)).exp() * 40.0;
                let n = 3.0 * tile.sample(u as f32 * 0.2, v as f32 * 0.05);
                hood_alpha.push(a);
                hood_rgb.push([28.0 + refl + n, 30.0 + refl + n, 34.0 + 1.1 * refl + n]);
            }
        }

        Self {
            cam,
            style,
            smooth: NoiseTile::new(style.seed ^ 0x5A, 512, 16),
            grain: NoiseTile::new(style.seed ^ 0x6B, 256, 1),
            col_azimuth_rad,
            vig_col,
            vig_row,
            crowns_px,
            hood_row0,
            hood_alpha,
            hood_rgb,
            sky_rgb,
            exposure,
            centre: CentreLine::default(),
            out_cam,
            half,
            row_f32: vec![0.0; w * 3],
        }
    }

    /// The camera of the output frames.
    pub fn camera(&self) -> &CameraModel {
        &self.out_cam
    }

    /// Bytes of one RGB8 output frame.
    pub fn frame_len(&self) -> usize {
        self.out_cam.width_px * self.out_cam.height_px * 3
    }

    /// Renders `scene` into `out` (RGB8, row-major, `frame_len()` bytes).
    /// Returns `false` (and leaves `out` alone) if `out` has the wrong size.
    pub fn render(&mut self, scene: &RoadScene, out: &mut [u8]) -> bool {
        if out.len() != self.frame_len() {
            return false;
        }
        let mut centre = std::mem::take(&mut self.centre);
        CentreLine::build(scene, MAX_FORWARD_M, 0.25, &mut centre);
        let frame = FrameInputs {
            centre: &centre,
            look: RoadLook::TwoLaneAsphalt {
                lane_width_m: scene.lane_width_m,
            },
            side_roads: &[],
            odometer_m: scene.odometer_m,
            yaw_rad: scene.yaw_rad,
            frame_seed: scene.frame_seed,
        };
        self.render_frame(&frame, out, None);
        self.centre = centre;
        true
    }

    /// Renders an arbitrary road ([`RoadView`]) into `out` (RGB8,
    /// `frame_len()` bytes); `window`: only those pixels are rendered (the
    /// rest is [`WINDOW_FILL`]; with a full-resolution renderer, the pixels
    /// outside cost nothing). Returns `false` (and
    /// leaves `out` alone) if `out` has the wrong size.
    pub fn render_view(
        &mut self,
        view: &RoadView,
        out: &mut [u8],
        window: Option<&Window>,
    ) -> bool {
        if out.len() != self.frame_len() {
            return false;
        }
        self.render_frame(&FrameInputs::of(view), out, window);
        true
    }

    /// [`Self::render_view`] without the fill: the pixels outside `window`
    /// are left as they are (a caller that keeps its frame buffer fills
    /// them once). Returns `false` (and leaves `out` alone) if `out` has
    /// the wrong size.
    pub fn render_view_inside(&mut self, view: &RoadView, out: &mut [u8], window: &Window) -> bool {
        if out.len() != self.frame_len() {
            return false;
        }
        self.render_frame_with(&FrameInputs::of(view), out, Some(window), false);
        true
    }

    fn render_frame(&mut self, f: &FrameInputs<'_>, out: &mut [u8], window: Option<&Window>) {
        self.render_frame_with(f, out, window, true);
    }

    fn render_frame_with(
        &mut self,
        f: &FrameInputs<'_>,
        out: &mut [u8],
        window: Option<&Window>,
        fill: bool,
    ) {
        let full = Window {
            rows: 0..self.cam.height_px,
            cols: 0..self.cam.width_px,
        };
        let (w, h) = (self.out_cam.width_px, self.out_cam.height_px);
        let win = window.map(|win| Window {
            rows: win.rows.start.min(h)..win.rows.end.min(h),
            cols: win.cols.start.min(w)..win.cols.end.min(w),
        });
        match self.half.take() {
            Some(mut half) => {
                // half size: the whole frame is rendered (a window saves
                // nothing here; use a full-resolution renderer for that)
                self.render_into(f, &mut half.buf, &full);
                upscale2x(
                    &half.buf,
                    self.cam.width_px,
                    self.cam.height_px,
                    &mut half.rows,
                    out,
                );
                self.half = Some(half);
            }
            None => self.render_into(f, out, win.as_ref().unwrap_or(&full)),
        }
        match &win {
            Some(win) if fill => fill_outside(out, w, h, win),
            _ => {}
        }
    }

    fn render_into(&mut self, f: &FrameInputs<'_>, out: &mut [u8], win: &Window) {
        let (w, h) = (self.cam.width_px, self.cam.height_px);
        let horizon = self.cam.horizon_row() as f32;
        let tree_bottom = horizon + 3.0 * h as f32 / 1208.0;
        let layout = Layout::of(f.look);
        let bins_per_rad = AZIMUTH_BINS as f32 / std::f32::consts::TAU;
        let yaw_bins = (f.yaw_rad.rem_euclid(std::f64::consts::TAU) as f32) * bins_per_rad;
        let noise_amp = self.style.sensor_noise * 3f32.sqrt() * 2.0;
        let mut spans = [SideSpan::default(); MAX_SIDE_ROADS];
        let mut rowf = std::mem::take(&mut self.row_f32);
        rowf.resize(w * 3, 0.0);
        for v in win.rows.start..win.rows.end.min(h) {
            let row = &mut out[v * w * 3..(v + 1) * w * 3];
            let vc = v as f32 + 0.5;
            let (ground, n_spans) = if vc > horizon {
                self.ground_row(v, f, &mut spans)
            } else {
                (None, 0)
            };
            let vr = self.vig_row[v];
            let hood = v >= self.hood_row0;
            for u in win.cols.start..win.cols.end.min(w) {
                let idx_h = if hood {
                    (v - self.hood_row0) * w + u
                } else {
                    0
                };
                let ha = if hood { self.hood_alpha[idx_h] } else { 0.0 };
                let mut c = if ha >= 1.0 {
                    [0.0; 3]
                } else {
                    let az_bin = yaw_bins + self.col_azimuth_rad[u] * bins_per_rad;
                    let bin = (az_bin as i64 as usize) & (AZIMUTH_BINS - 1);
                    let crown_top = horizon - self.crowns_px[bin];
                    if vc >= crown_top && vc < tree_bottom {
                        self.tree(az_bin, vc, crown_top)
                    } else if let Some(g) = &ground {
                        self.ground_pixel(g, u, &layout, &spans[..n_spans])
                    } else {
                        self.sky(v, az_bin, horizon)
                    }
                };
                if ha > 0.0 {
                    let hc = self.hood_rgb[idx_h];
                    for k in 0..3 {
                        c[k] += (hc[k] - c[k]) * ha;
                    }
                }
                let vig = 1.0 - 0.18 * (self.vig_col[u] + vr);
                let n = if noise_amp > 0.0 {
                    let hsh =
                        hash64(f.frame_seed.wrapping_mul(0x1_0000_0001) ^ ((v * w + u) as u64));
                    (unit_f32(hsh) - 0.5) * noise_amp
                } else {
                    0.0
                };
                let px = &mut rowf[u * 3..u * 3 + 3];
                for k in 0..3 {
                    px[k] = c[k] * self.exposure[k] * vig + n;
                }
            }
            // to 8 bits in a loop of its own (one the compiler vectorises)
            let cols = win.cols.start * 3..win.cols.end.min(w) * 3;
            for (o, &x) in row[cols.clone()].iter_mut().zip(&rowf[cols]) {
                *o = round_u8(x.clamp(0.0, 255.0));
            }
        }
        self.row_f32 = rowf;
    }

    fn sky(&self, v: usize, az_bin: f32, horizon: f32) -> [f32; 3] {
        let base = self.sky_rgb[v];
        // clouds: world-anchored in azimuth, flattened towards the horizon
        let x = az_bin * 0.03;
        let y = v as f32 * 0.09;
        let cl = 0.6 * self.smooth.sample(x + 31.0, y)
            + 0.4 * self.smooth.sample(x * 4.0, y * 4.0 + 77.0);
        let k = (cl - 0.55).max(0.0) * 160.0 * (1.0 - (v as f32 / horizon).powi(4)).max(0.0);
        [base[0] + k, base[1] + k, base[2] + k * 0.9]
    }

    fn tree(&self, az_bin: f32, vc: f32, crown_top: f32) -> [f32; 3] {
        let leaf = self.smooth.sample(az_bin * 1.3, vc * 1.5)
            + 0.35 * self.grain.sample(az_bin * 0.7, vc * 0.9);
        // darker towards the base, lighter tops
        let depth = ((vc - crown_top) / 40.0).clamp(0.0, 1.0);
        let f = (0.55 + 0.7 * leaf) * (1.1 - 0.35 * depth);
        [35.0 * f, 60.0 * f, 30.0 * f]
    }

    /// The row's road geometry, and the side roads' spans on it (into
    /// `spans`; how many).
    fn ground_row(
        &self,
        v: usize,
        f: &FrameInputs<'_>,
        spans: &mut [SideSpan; MAX_SIDE_ROADS],
    ) -> (Option<GroundRowCache>, usize) {
        let Some(g) = self.cam.ground_row(v as f64 + 0.5) else {
            return (None, 0);
        };
        let g_next = self.cam.ground_row(v as f64 + 1.5);
        let depth_m = g_next.map_or(1.0, |n| (g.forward_m - n.forward_m).abs());
        let haze = 1.0 - (-g.forward_m / 900.0).exp() as f32;
        let foot = g.right_per_col_m.max(depth_m) as f32;
        // fade each texture octave once its cell is smaller than ~2 pixels
        let lod = |cell_m: f32| (1.0 - foot / (2.0 * cell_m)).clamp(0.0, 1.0);
        let mut n = 0;
        for sr in f.side_roads.iter().take(MAX_SIDE_ROADS) {
            if let Some((lo, hi)) = side_interval(sr, g.forward_m) {
                spans[n] = SideSpan {
                    l_lo: lo as f32,
                    l_hi: hi as f32,
                    gravel: sr.gravel,
                };
                n += 1;
            }
        }
        // car-frame left at column u: -(right0 + u * dright)
        let car_l0 = -(g.right_at_col0_m) as f32;
        let car_dl = -(g.right_per_col_m) as f32;
        let Some(c) = f.centre.at(g.forward_m) else {
            return (
                Some(GroundRowCache {
                    road: false,
                    l0: 0.0,
                    dl: 0.0,
                    half_px: 0.0,
                    s_m: (g.forward_m + f.odometer_m) as f32,
                    dash: 0.0,
                    amp: [lod(4.0), lod(0.35), lod(0.03)],
                    haze,
                    shade: 0.0,
                    car_l0,
                    car_dl,
                }),
                n,
            );
        };
        let cos = c.heading_rad.cos();
        // l across the road, from the centre line
        let l0 = (-(g.right_at_col0_m) - c.left_m) * cos;
        let dl = -g.right_per_col_m * cos;
        let s = c.arc_m + f.odometer_m;
        let ds = depth_m / cos.max(0.2);
        let dash = dash_coverage(s, ds);
        (
            Some(GroundRowCache {
                road: true,
                l0: l0 as f32,
                dl: dl as f32,
                half_px: (0.5 * dl.abs()) as f32,
                s_m: s as f32,
                dash,
                amp: [lod(4.0), lod(0.35), lod(0.03)],
                haze,
                shade: self.style.shadows,
                car_l0,
                car_dl,
            }),
            n,
        )
    }

    fn ground_pixel(
        &self,
        g: &GroundRowCache,
        u: usize,
        layout: &Layout,
        spans: &[SideSpan],
    ) -> [f32; 3] {
        let haze_rgb = [196.0, 208.0, 220.0];
        let car_l = g.car_l0 + g.car_dl * u as f32;
        if !g.road && spans.is_empty() {
            let k = g.haze;
            return [
                70.0 + (haze_rgb[0] - 70.0) * k,
                105.0 + (haze_rgb[1] - 105.0) * k,
                45.0 + (haze_rgb[2] - 45.0) * k,
            ];
        }
        let l = if g.road {
            g.l0 + g.dl * u as f32
        } else {
            car_l
        };
        let s = g.s_m;
        let big = if g.amp[0] > 0.0 {
            g.amp[0] * (self.smooth.sample(l * 4.0, s * 4.0) - 0.5) + 0.5
        } else {
            0.5
        };
        let mid = if g.amp[1] > 0.0 {
            g.amp[1] * (self.smooth.sample(l * 45.7 + 101.0, s * 45.7 + 33.0) - 0.5)
        } else {
            0.0
        };
        let grain = if g.amp[2] > 0.0 {
            g.amp[2] * (self.grain.sample(l * 33.0, s * 33.0) - 0.5)
        } else {
            0.0
        };
        let gf = 0.75 + 0.35 * big + 0.25 * mid + 0.1 * grain;
        let mut c = [70.0 * gf, 105.0 * gf, 45.0 * gf];
        // side roads under the main road (the main road's markings stay)
        let half_car = 0.5 * g.car_dl.abs();
        for sp in spans {
            let cs = coverage(car_l, half_car, (sp.l_lo, sp.l_hi));
            if cs > 0.0 {
                let surf = if sp.gravel {
                    let f = 0.85 + 0.3 * grain + 0.3 * mid;
                    [140.0 * f, 130.0 * f, 115.0 * f]
                } else {
                    let f = 0.82 + 0.2 * big + 0.1 * grain + 0.1 * mid;
                    [95.0 * f, 95.0 * f, 98.0 * f]
                };
                mix(&mut c, surf, cs);
            }
        }
        let h = g.half_px;
        let cg = if g.road {
            coverage(l, h, layout.gravel)
        } else {
            0.0
        };
        if cg > 0.0 {
            let f = 0.85 + 0.3 * grain + 0.3 * mid;
            mix(&mut c, [140.0 * f, 130.0 * f, 115.0 * f], cg);
            let ca = coverage(l, h, layout.asphalt);
            if ca > 0.0 {
                let f = 0.82 + 0.2 * big + 0.1 * grain + 0.1 * mid;
                mix(&mut c, [95.0 * f, 95.0 * f, 98.0 * f], ca);
                let paint = [228.0, 228.0, 220.0];
                for (i, &line) in layout.lines.iter().enumerate() {
                    let mut cm = coverage(l, h, line);
                    if i == 1 {
                        cm *= g.dash;
                    }
                    if cm > 0.0 {
                        mix(&mut c, paint, cm * (0.93 + 0.3 * grain));
                    }
                }
            }
        }
        if g.shade > 0.0 {
            // tree shadows: soft patches anchored to the road
            let sh = self.smooth.sample(l * 1.1 + 300.0, s * 0.55 + 200.0);
            let k = ((sh - 0.52) * 8.0).clamp(0.0, 1.0) * g.shade * 0.45;
            for x in &mut c {
                *x *= 1.0 - k;
            }
        }
        if g.haze > 0.0 {
            mix(&mut c, haze_rgb, g.haze);
        }
        c
    }
}

/// What one frame is made of (borrowed from a [`RoadView`] or built from a
/// [`RoadScene`]).
struct FrameInputs<'a> {
    centre: &'a CentreLine,
    look: RoadLook,
    side_roads: &'a [SideRoadView],
    odometer_m: f64,
    yaw_rad: f64,
    frame_seed: u64,
}

impl<'a> FrameInputs<'a> {
    fn of(view: &'a RoadView) -> Self {
        Self {
            centre: &view.centre,
            look: view.look,
            side_roads: &view.side_roads,
            odometer_m: view.odometer_m,
            yaw_rad: view.yaw_rad,
            frame_seed: view.frame_seed,
        }
    }
}

/// The car-frame left interval (m) a side road covers on the ground row at
/// `forward_m`, if any: the strip |n . (p - p0)| <= w / 2, 0 <= d . (p - p0)
/// <= length, with d the road's direction and n its left normal.
fn side_interval(sr: &SideRoadView, forward_m: f64) -> Option<(f64, f64)> {
    let (df, dl) = (sr.dir_forward, sr.dir_left);
    let fr = forward_m - sr.forward_m;
    let hw = 0.5 * sr.width_m;
    const EPS: f64 = 1e-6;
    // across: |-dl fr + df (l - l0)| <= hw
    let (mut lo, mut hi) = if df.abs() > EPS {
        let a = sr.left_m + (dl * fr - hw) / df;
        let b = sr.left_m + (dl * fr + hw) / df;
        (a.min(b), a.max(b))
    } else if (dl * fr).abs() <= hw {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        return None;
    };
    // along: 0 <= df fr + dl (l - l0) <= length
    if dl.abs() > EPS {
        let a = sr.left_m - df * fr / dl;
        let b = sr.left_m + (sr.length_m - df * fr) / dl;
        lo = lo.max(a.min(b));
        hi = hi.min(a.max(b));
    } else if !(0.0..=sr.length_m).contains(&(df * fr)) {
        return None;
    }
    (lo < hi && lo.is_finite() && hi.is_finite()).then_some((lo, hi))
}

/// Fills everything outside `win` with [`WINDOW_FILL`].
pub fn fill_outside(out: &mut [u8], w: usize, h: usize, win: &Window) {
    for v in 0..h {
        let row = &mut out[v * w * 3..(v + 1) * w * 3];
        if win.rows.contains(&v) {
            row[..win.cols.start * 3].fill(WINDOW_FILL);
            row[win.cols.end * 3..].fill(WINDOW_FILL);
        } else {
            row.fill(WINDOW_FILL);
        }
    }
}

/// Bilinear 2x upscale of an RGB8 `w` x `h` image into `out` (2w x 2h),
/// pixel centres aligned (each output pixel is 3/4 of the nearer source
/// pixel and 1/4 of the next one, per axis; edges clamp).
fn upscale2x(src: &[u8], w: usize, h: usize, rows: &mut [Vec<u16>; 2], out: &mut [u8]) {
    let ow = 2 * w;
    // horizontal pass of source row `y` into `dst` (values x4)
    let hpass = |y: usize, dst: &mut [u16]| {
        let r = &src[y * w * 3..(y + 1) * w * 3];
        for x in 0..w {
            let xl = x.saturating_sub(1);
            let xr = (x + 1).min(w - 1);
            for k in 0..3 {
                let c = u16::from(r[x * 3 + k]);
                dst[(2 * x) * 3 + k] = 3 * c + u16::from(r[xl * 3 + k]);
                dst[(2 * x + 1) * 3 + k] = 3 * c + u16::from(r[xr * 3 + k]);
            }
        }
    };
    let [cur, other] = rows;
    for y in 0..h {
        hpass(y, cur);
        for (dy, ny) in [(0usize, y.saturating_sub(1)), (1, (y + 1).min(h - 1))] {
            hpass(ny, other);
            let o = &mut out[(2 * y + dy) * ow * 3..(2 * y + dy + 1) * ow * 3];
            for i in 0..ow * 3 {
                o[i] = ((3 * u32::from(cur[i]) + u32::from(other[i]) + 8) / 16) as u8;
            }
        }
    }
}

/// Per-row road geometry for the pixel loop.
#[derive(Clone, Copy, Debug)]
struct GroundRowCache {
    road: bool,
    l0: f32,
    dl: f32,
    half_px: f32,
    s_m: f32,
    dash: f32,
    amp: [f32; 3],
    haze: f32,
    shade: f32,
    /// Car-frame left (m) at column 0 and its change per column (side roads).
    car_l0: f32,
    car_dl: f32,
}

fn mix(c: &mut [f32; 3], to: [f32; 3], a: f32) {
    for k in 0..3 {
        c[k] += (to[k] - c[k]) * a;
    }
}

/// Fraction of the pixel [l - h, l + h] inside [a, b].
#[inline]
fn coverage(l: f32, h: f32, (a, b): (f32, f32)) -> f32 {
    let h = h.max(1e-4);
    ((b.min(l + h) - a.max(l - h)) / (2.0 * h)).clamp(0.0, 1.0)
}

/// Fraction of the arc interval [s - ds/2, s + ds/2] that is painted dash.
fn dash_coverage(s_m: f64, ds_m: f64) -> f32 {
    let prim = |x: f64| {
        let p = (x / DASH_PERIOD_M).floor();
        p * DASH_ON_M + (x - p * DASH_PERIOD_M).min(DASH_ON_M)
    };
    let ds = ds_m.max(1e-3);
    ((prim(s_m + 0.5 * ds) - prim(s_m - 0.5 * ds)) / ds).clamp(0.0, 1.0) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upscale_is_bilinear() {
        // 2x1 image: black, white -> 4x2: 0, 64, 191, 255 per row
        let src = [0u8, 0, 0, 255, 255, 255];
        let mut rows = [vec![0u16; 12], vec![0u16; 12]];
        let mut out = [0u8; 24];
        upscale2x(&src, 2, 1, &mut rows, &mut out);
        let r: Vec<u8> = out.iter().step_by(3).copied().collect();
        assert_eq!(r, [0, 64, 191, 255, 0, 64, 191, 255]);
    }

    #[test]
    fn coverage_and_dashes() {
        assert_eq!(coverage(0.0, 0.5, (-1.0, 1.0)), 1.0);
        assert_eq!(coverage(5.0, 0.5, (-1.0, 1.0)), 0.0);
        assert!((coverage(1.0, 0.5, (-1.0, 1.0)) - 0.5).abs() < 1e-6);
        assert_eq!(dash_coverage(1.0, 0.1), 1.0);
        assert_eq!(dash_coverage(6.0, 0.1), 0.0);
        // a footprint of many periods averages to on / period
        assert!((dash_coverage(100.0, 120.0) - 0.25).abs() < 1e-6);
    }
}
