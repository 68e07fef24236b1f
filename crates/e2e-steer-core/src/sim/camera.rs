//! The simulated front camera: what the Sekonix sees from a pose on a
//! [`Track`] (the road ahead along the expert line, its look, the side
//! roads), rendered by [`crate::synth`] and JPEG-encoded by libjpeg-turbo
//! as the car's camera driver does (quality 90, 4:2:0 chroma subsampling,
//! baseline Huffman tables). Pure: the pose and the frame index are
//! arguments; the same inputs give the same bytes.

use super::track::{RoadStyle, Track};
use super::vehicle::Pose;
use crate::synth::render::fill_outside;
use crate::synth::{
    CameraModel, CentreLine, Renderer, RoadLook, RoadView, SideRoadView, Style, Window,
};
use serde::{Deserialize, Serialize};

/// How far ahead the road is drawn, m.
pub const VIEW_AHEAD_M: f64 = 600.0;
/// Step of the centre-line points handed to the renderer, m.
const PATH_STEP_M: f64 = 1.0;

/// What is rendered of each frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RenderMode {
    /// Every pixel, at full resolution.
    Full,
    /// Half resolution, upscaled 2x (softer, ~4x cheaper; the default).
    #[default]
    Half,
    /// Only the node's crop (full resolution inside, grey outside): the
    /// cheap mode. The model sees the same pixels as `full`.
    Crop,
    /// Only the node's crop, rendered at a quarter of the resolution in
    /// each axis (the model's input is a fifth of the crop) and replicated
    /// 4x4 into the window, grey outside: the cheapest mode. The model
    /// sees about the pixels it would at its own resolution, blockier.
    CropLow,
}

/// What the harness hands the node of each rendered frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPayload {
    /// The camera's JPEG (`sensor_msgs/CompressedImage`, libjpeg-turbo):
    /// the node's decode path is the car's.
    #[default]
    Jpeg,
    /// The rendered frame as it is (`sensor_msgs/Image`, `rgb8`): no JPEG
    /// encode in the camera, no decode in the node, whose raw-image path
    /// (crop, resize) and model run as for a camera that publishes raw
    /// images. `--fast` only: the cheapest way through the node.
    Raw,
}

/// What the harness does with the node's pre-processing crop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeCrop {
    /// The node's `preprocess` is used as it is: its frame size must be the
    /// camera's (the default).
    #[default]
    Keep,
    /// The harness maps the node's crop (given for its `frame_width` x
    /// `frame_height`) onto this camera's frame ([`CameraParams::fit_crop`])
    /// and sets the node's frame size to the camera's. With a camera of
    /// the model's input scale (384x242 for the EBM-paper crop) the crop
    /// is the model's input and the node's resize a copy.
    Fit,
}

/// A crop of a frame: rows `top..bottom`, columns `left..right`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CropRect {
    pub top: usize,
    pub bottom: usize,
    pub left: usize,
    pub right: usize,
}

/// `crop_low`: the resolution divisor.
pub const CROP_LOW_FACTOR: usize = 4;

/// Camera settings (the scenario's `camera:`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraParams {
    /// Frame size (the optics scale with it; the node's crop must too).
    pub width_px: usize,
    pub height_px: usize,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// JPEG quality (1..100), 4:2:0.
    pub jpeg_quality: i32,
    pub render: RenderMode,
    /// JPEG (default) or the raw frame (`--fast` only).
    pub payload: CameraPayload,
    /// Keep the node's crop (default) or fit it to this camera's size.
    pub node_crop: NodeCrop,
    /// The crop rendered in `crop` mode: rows, columns of the frame
    /// (the node's `preprocess.crop_*`), before scaling to this size.
    pub crop_rows: (usize, usize),
    pub crop_cols: (usize, usize),
    /// Camera position ahead of the rear axle, m.
    pub forward_m: f64,
    /// World look.
    pub texture_seed: u64,
    pub time_of_day_h: f32,
    pub shadows: f32,
    pub sensor_noise: f32,
}

impl Default for CameraParams {
    fn default() -> Self {
        Self {
            width_px: 1920,
            height_px: 1208,
            rate_hz: 30.0,
            jpeg_quality: 90,
            render: RenderMode::Half,
            payload: CameraPayload::Jpeg,
            node_crop: NodeCrop::Keep,
            crop_rows: (520, 864),
            crop_cols: (300, 1620),
            forward_m: 1.9,
            texture_seed: 7,
            time_of_day_h: 13.0,
            shadows: 0.0,
            sensor_noise: 0.5,
        }
    }
}

/// Why a camera could not be built or a frame not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("camera: {0}")]
    Params(String),
    #[error("JPEG encoder (libjpeg-turbo): {0}")]
    Jpeg(#[from] turbojpeg::Error),
}

impl CameraParams {
    pub fn validate(&self) -> Result<(), CameraError> {
        let bad = |m: String| Err(CameraError::Params(m));
        if !(16..=8192).contains(&self.width_px) || !(16..=8192).contains(&self.height_px) {
            return bad(format!(
                "frame size {}x{} must be within 16..8192",
                self.width_px, self.height_px
            ));
        }
        if !(self.rate_hz.is_finite() && (1.0..=120.0).contains(&self.rate_hz)) {
            return bad(format!("rate_hz {} must be within 1..120", self.rate_hz));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return bad(format!(
                "jpeg_quality {} must be within 1..100",
                self.jpeg_quality
            ));
        }
        if !(self.forward_m.is_finite() && (0.0..=5.0).contains(&self.forward_m)) {
            return bad(format!("forward_m {} must be within 0..5", self.forward_m));
        }
        Ok(())
    }

    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    /// `crop` (of a `from_w` x `from_h` frame) on this camera's frame: each
    /// edge scaled and rounded, as [`Self::crop_window`] does. An axis whose
    /// size then comes within one pixel of the model's input (`out_w` x
    /// `out_h`) is set to it from its first row or column, so the node's
    /// resize is a copy (for the EBM-paper crop on a 384x242 camera: rows
    /// 104..173 become 104..172, the 1.2 % vertical squash the full-size
    /// resize of 344 rows into 68 makes anyway). `None` if the crop falls
    /// outside the frame or comes out empty.
    pub fn fit_crop(
        &self,
        crop: CropRect,
        (from_w, from_h): (usize, usize),
        (out_w, out_h): (usize, usize),
    ) -> Option<CropRect> {
        if from_w == 0 || from_h == 0 {
            return None;
        }
        let sx = self.width_px as f64 / from_w as f64;
        let sy = self.height_px as f64 / from_h as f64;
        let f = |v: usize, s: f64| (v as f64 * s).round() as usize;
        let snap = |lo: usize, hi: usize, out: usize| {
            if hi.abs_diff(lo).abs_diff(out) <= 1 {
                (lo, lo + out)
            } else {
                (lo, hi)
            }
        };
        let (top, bottom) = snap(f(crop.top, sy), f(crop.bottom, sy), out_h);
        let (left, right) = snap(f(crop.left, sx), f(crop.right, sx), out_w);
        let fits =
            top < bottom && bottom <= self.height_px && left < right && right <= self.width_px;
        fits.then_some(CropRect {
            top,
            bottom,
            left,
            right,
        })
    }

    /// The crop window scaled from 1920x1208 to this frame size.
    pub fn crop_window(&self) -> Window {
        let sx = self.width_px as f64 / 1920.0;
        let sy = self.height_px as f64 / 1208.0;
        let f = |v: usize, s: f64| (v as f64 * s).round() as usize;
        Window {
            rows: f(self.crop_rows.0, sy).saturating_sub(1)
                ..(f(self.crop_rows.1, sy) + 1).min(self.height_px),
            cols: f(self.crop_cols.0, sx).saturating_sub(1)
                ..(f(self.crop_cols.1, sx) + 1).min(self.width_px),
        }
    }
}

/// The road view from `pose` on `track` (camera `forward_m` ahead of the
/// rear axle); `hint_s_m`: near where on the expert line the car is.
pub fn road_view(
    track: &Track,
    pose: &Pose,
    forward_m: f64,
    hint_s_m: f64,
    frame_seed: u64,
    view: &mut RoadView,
) {
    let (cx, cy) = pose.point(forward_m, 0.0);
    let line = track.expert();
    let foot = line.project(cx, cy, Some((hint_s_m + forward_m, 40.0)));
    let (sn, cs) = pose.yaw_rad.sin_cos();
    let to_cam = |x: f64, y: f64| {
        let (dx, dy) = (x - cx, y - cy);
        (dx * cs + dy * sn, -dx * sn + dy * cs)
    };
    let n = (VIEW_AHEAD_M / PATH_STEP_M) as usize + 2;
    let path = (0..n).map(|i| {
        let s = foot.s_m + i as f64 * PATH_STEP_M;
        let p = line.at(s);
        let (f, l) = to_cam(p.x_m, p.y_m);
        let rel = super::line::wrap_pi(p.heading_rad - pose.yaw_rad);
        (f, l, rel, s - foot.s_m)
    });
    CentreLine::from_path(path, VIEW_AHEAD_M, 0.25, &mut view.centre);
    view.look = match track.style {
        RoadStyle::Asphalt => RoadLook::TwoLaneAsphalt {
            lane_width_m: track.lane_width_m,
        },
        RoadStyle::Gravel => RoadLook::Gravel {
            width_m: track.lane_width_m,
        },
    };
    view.side_roads.clear();
    for sr in track.side_roads() {
        let w = sr.world;
        if (sr.s_m - foot.s_m) < -30.0 || (sr.s_m - foot.s_m) > VIEW_AHEAD_M {
            continue;
        }
        let (f, l) = to_cam(w.x_m, w.y_m);
        let rel = w.heading_rad - pose.yaw_rad;
        view.side_roads.push(SideRoadView {
            forward_m: f,
            left_m: l,
            dir_forward: rel.cos(),
            dir_left: rel.sin(),
            width_m: w.width_m,
            length_m: w.length_m,
            gravel: track.style == RoadStyle::Gravel,
        });
    }
    view.odometer_m = foot.s_m;
    view.yaw_rad = pose.yaw_rad;
    view.frame_seed = frame_seed;
}

/// `crop_low`: the small frame's window replicated into `out` (`w` x `h`
/// RGB8), each small pixel a 4x4 block; the pixels outside the window are
/// not touched (the caller filled them once with the grey).
fn replicate(low: &LowRes, w: usize, out: &mut [u8]) {
    let k = CROP_LOW_FACTOR;
    let sw = low.renderer.camera().width_px;
    let sh = low.renderer.camera().height_px;
    let win = &low.out_window;
    let cols = win.cols.start * 3..win.cols.end * 3;
    let mut prev_sv = None;
    for v in win.rows.clone() {
        let sv = (v / k).min(sh.saturating_sub(1));
        let (head, rest) = out.split_at_mut((v * w * 3).min(out.len()));
        let Some(row) = rest.get_mut(cols.clone()) else {
            return;
        };
        // the rows of one small row are alike: copy the one above
        if prev_sv == Some(sv) {
            if let Some(above) = head.get((v - 1) * w * 3..) {
                row.copy_from_slice(&above[cols.clone()]);
                continue;
            }
        }
        prev_sv = Some(sv);
        let src = &low.buf[sv * sw * 3..(sv + 1) * sw * 3];
        for (u, px) in win.cols.clone().zip(row.chunks_exact_mut(3)) {
            let su = (u / k).min(sw.saturating_sub(1));
            px.copy_from_slice(&src[su * 3..su * 3 + 3]);
        }
    }
}

/// Renderer + JPEG encoder with their buffers (allocated once).
pub struct SimCamera {
    params: CameraParams,
    renderer: Renderer,
    window: Option<Window>,
    view: RoadView,
    rgb: Vec<u8>,
    jpeg: Vec<u8>,
    jpeg_len: usize,
    compressor: turbojpeg::Compressor,
    low: Option<LowRes>,
}

/// `crop_low`: the small renderer, its frame and window.
struct LowRes {
    renderer: Renderer,
    buf: Vec<u8>,
    window: Window,
    /// The output window (full size).
    out_window: Window,
}

impl SimCamera {
    pub fn new(params: &CameraParams) -> Result<Self, CameraError> {
        params.validate()?;
        let cam = CameraModel::with_size(params.width_px, params.height_px);
        let style = Style {
            seed: params.texture_seed,
            time_of_day_h: params.time_of_day_h,
            shadows: params.shadows,
            sensor_noise: params.sensor_noise,
        };
        let (renderer, window) = match params.render {
            RenderMode::Full | RenderMode::CropLow => (Renderer::new(cam, style), None),
            RenderMode::Half => (Renderer::half_res(cam, style), None),
            RenderMode::Crop => (Renderer::new(cam, style), Some(params.crop_window())),
        };
        let low = (params.render == RenderMode::CropLow).then(|| {
            let k = CROP_LOW_FACTOR;
            let small = CameraModel {
                height_m: cam.height_m,
                ..CameraModel::with_size(params.width_px / k, params.height_px / k)
            };
            let out_window = params.crop_window();
            let window = Window {
                rows: out_window.rows.start / k
                    ..out_window.rows.end.div_ceil(k).min(small.height_px),
                cols: out_window.cols.start / k
                    ..out_window.cols.end.div_ceil(k).min(small.width_px),
            };
            let renderer = Renderer::new(small, style);
            LowRes {
                buf: vec![0; renderer.frame_len()],
                renderer,
                window,
                out_window,
            }
        });
        let mut compressor = turbojpeg::Compressor::new()?;
        compressor.set_quality(params.jpeg_quality)?;
        compressor.set_subsamp(turbojpeg::Subsamp::Sub2x2)?;
        compressor.set_optimize(false)?;
        let cap = compressor.buf_len(params.width_px, params.height_px)?;
        let mut rgb = vec![0; renderer.frame_len()];
        let outside = window.as_ref().or(low.as_ref().map(|l| &l.out_window));
        if let Some(win) = outside {
            fill_outside(&mut rgb, params.width_px, params.height_px, win);
        }
        Ok(Self {
            rgb,
            params: params.clone(),
            renderer,
            window,
            view: RoadView {
                centre: CentreLine::default(),
                look: RoadLook::Gravel { width_m: 4.0 },
                side_roads: Vec::new(),
                odometer_m: 0.0,
                yaw_rad: 0.0,
                frame_seed: 0,
            },
            jpeg: vec![0; cap],
            jpeg_len: 0,
            compressor,
            low,
        })
    }

    pub fn params(&self) -> &CameraParams {
        &self.params
    }

    /// Renders the frame seen from `pose` (RGB8, row-major) and returns it.
    pub fn render(&mut self, track: &Track, pose: &Pose, hint_s_m: f64, frame_seed: u64) -> &[u8] {
        road_view(
            track,
            pose,
            self.params.forward_m,
            hint_s_m,
            frame_seed,
            &mut self.view,
        );
        // with a window, the grey outside it was filled once (`new`)
        match (self.low.as_mut(), self.window.as_ref()) {
            (Some(low), _) => {
                low.renderer
                    .render_view_inside(&self.view, &mut low.buf, &low.window);
                replicate(low, self.params.width_px, &mut self.rgb);
            }
            (None, Some(win)) => {
                self.renderer
                    .render_view_inside(&self.view, &mut self.rgb, win);
            }
            (None, None) => {
                self.renderer.render_view(&self.view, &mut self.rgb, None);
            }
        }
        &self.rgb
    }

    /// Renders and JPEG-encodes the frame seen from `pose`.
    pub fn capture_jpeg(
        &mut self,
        track: &Track,
        pose: &Pose,
        hint_s_m: f64,
        frame_seed: u64,
    ) -> Result<&[u8], CameraError> {
        self.render(track, pose, hint_s_m, frame_seed);
        self.encode_last()
    }

    /// JPEG of the frame rendered last.
    pub fn encode_last(&mut self) -> Result<&[u8], CameraError> {
        let image = turbojpeg::Image {
            pixels: &self.rgb[..],
            width: self.params.width_px,
            pitch: self.params.width_px * 3,
            height: self.params.height_px,
            format: turbojpeg::PixelFormat::RGB,
        };
        self.jpeg_len = self.compressor.compress_to_slice(image, &mut self.jpeg)?;
        Ok(&self.jpeg[..self.jpeg_len])
    }

    /// The RGB8 frame rendered last.
    pub fn rgb(&self) -> &[u8] {
        &self.rgb
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::generator::{generate, GeneratorOptions};
    use crate::sim::track::Direction;

    fn small(render: RenderMode) -> CameraParams {
        CameraParams {
            width_px: 480,
            height_px: 302,
            render,
            sensor_noise: 0.0,
            ..CameraParams::default()
        }
    }

    /// The mean column of the road (grey: green not above red) in `row`.
    fn road_centroid(rgb: &[u8], width: usize, row: usize) -> f64 {
        let (mut sum, mut n) = (0.0, 0.0);
        for c in 0..width {
            let p = &rgb[(row * width + c) * 3..][..3];
            let (r, g) = (f64::from(p[0]), f64::from(p[1]));
            if g < r + 8.0 {
                sum += c as f64;
                n += 1.0;
            }
        }
        assert!(n > 0.0, "no road in row {row}");
        sum / n
    }

    #[test]
    fn the_road_moves_in_the_image_with_the_pose_and_the_jpeg_is_the_cameras() {
        let road = generate(&GeneratorOptions {
            length_m: 300.0,
            ..Default::default()
        })
        .unwrap();
        let track = road.track(Direction::Forward).unwrap();
        // the start is a straight
        let s = track.start_s_m() + 10.0;
        let p = track.expert().at(s);
        let pose = |offset_m: f64, dyaw: f64| {
            let (sn, cs) = p.heading_rad.sin_cos();
            Pose {
                x_m: p.x_m - offset_m * sn,
                y_m: p.y_m + offset_m * cs,
                yaw_rad: p.heading_rad + dyaw,
            }
        };
        let params = small(RenderMode::Full);
        let mut cam = SimCamera::new(&params).unwrap();
        // a row in the lower part of the node's crop (rows 520..864 of 1208)
        let row = 820 * params.height_px / 1208;
        let w = params.width_px;
        let centred = road_centroid(cam.render(&track, &pose(0.0, 0.0), s, 0), w, row);
        assert!(
            (centred - w as f64 / 2.0).abs() < 0.05 * w as f64,
            "{centred}"
        );
        // left of the line: the road is to the right; yawed left: too
        let left = road_centroid(cam.render(&track, &pose(1.0, 0.0), s, 0), w, row);
        let right = road_centroid(cam.render(&track, &pose(-1.0, 0.0), s, 0), w, row);
        let yawed = road_centroid(cam.render(&track, &pose(0.0, 0.1), s, 0), w, row);
        assert!(
            left > centred + 10.0 && right < centred - 10.0,
            "{left} {centred} {right}"
        );
        assert!(
            (left - centred + right - centred).abs() < 5.0,
            "symmetric: {left} {right}"
        );
        assert!(yawed > centred + 10.0, "{yawed}");
        // the same inputs give the same bytes; the JPEG is 4:2:0 at the size
        let a = cam
            .capture_jpeg(&track, &pose(0.3, 0.0), s, 7)
            .unwrap()
            .to_vec();
        let b = cam
            .capture_jpeg(&track, &pose(0.3, 0.0), s, 7)
            .unwrap()
            .to_vec();
        assert_eq!(a, b);
        let h = turbojpeg::read_header(&a).unwrap();
        assert_eq!((h.width, h.height), (params.width_px, params.height_px));
        assert_eq!(h.subsamp, turbojpeg::Subsamp::Sub2x2);
    }

    #[test]
    fn a_fitted_crop_is_the_models_input_on_a_camera_of_its_scale() {
        let paper = CropRect {
            top: 520,
            bottom: 864,
            left: 300,
            right: 1620,
        };
        let cam = |w, h| CameraParams {
            width_px: w,
            height_px: h,
            ..CameraParams::default()
        };
        let fit = |c: &CameraParams, crop| c.fit_crop(crop, (1920, 1208), (264, 68));
        // a fifth: 104.17..173.09 rounds to 69 rows, snapped to the 68 of the input
        let small = fit(&cam(384, 242), paper).unwrap();
        assert_eq!(
            (small.top, small.bottom, small.left, small.right),
            (104, 172, 60, 324)
        );
        // the full-size camera keeps the crop as it is
        assert_eq!(fit(&cam(1920, 1208), paper), Some(paper));
        // half size: 260..432 x 150..810, larger than the input, not snapped
        let half = fit(&cam(960, 604), paper).unwrap();
        assert_eq!(
            (half.top, half.bottom, half.left, half.right),
            (260, 432, 150, 810)
        );
        // two pixels off the input is left alone: 1/5.1 of the width
        let off = fit(&cam(376, 242), paper).unwrap();
        assert_eq!((off.left, off.right), (59, 317));
        // inside the frame the camera renders (crop mode's window)
        let win = cam(384, 242).crop_window();
        assert!(win.rows.start <= small.top && small.bottom <= win.rows.end);
        assert!(win.cols.start <= small.left && small.right <= win.cols.end);
        // outside the frame, empty, or of a zero-sized frame: none
        let low = CropRect {
            top: 1200,
            bottom: 1208,
            ..paper
        };
        assert!(fit(&cam(384, 242), low).is_some());
        let past = CropRect {
            bottom: 1300,
            ..paper
        };
        assert_eq!(fit(&cam(384, 242), past), None);
        let empty = CropRect {
            top: 520,
            bottom: 521,
            ..paper
        };
        assert_eq!(fit(&cam(384, 242), empty), None);
        assert_eq!(cam(384, 242).fit_crop(paper, (0, 1208), (264, 68)), None);
    }

    #[test]
    fn crop_mode_renders_the_crop_like_full_and_nothing_outside() {
        let road = generate(&GeneratorOptions {
            length_m: 300.0,
            ..Default::default()
        })
        .unwrap();
        let track = road.track(Direction::Reverse).unwrap();
        let s = track.start_s_m() + 30.0;
        let p = track.expert().at(s);
        let pose = Pose {
            x_m: p.x_m,
            y_m: p.y_m,
            yaw_rad: p.heading_rad,
        };
        let full_p = small(RenderMode::Full);
        let crop_p = small(RenderMode::Crop);
        let full = SimCamera::new(&full_p)
            .unwrap()
            .render(&track, &pose, s, 3)
            .to_vec();
        let crop = SimCamera::new(&crop_p)
            .unwrap()
            .render(&track, &pose, s, 3)
            .to_vec();
        let win = crop_p.crop_window();
        let w = crop_p.width_px;
        let px = |v: &[u8], r: usize, c: usize| v[(r * w + c) * 3..][..3].to_vec();
        let (r_in, c_in) = (
            (win.rows.start + win.rows.end) / 2,
            (win.cols.start + win.cols.end) / 2,
        );
        assert_eq!(px(&full, r_in, c_in), px(&crop, r_in, c_in));
        // outside the crop: the window's grey
        let grey = vec![crate::synth::WINDOW_FILL; 3];
        assert_eq!(px(&crop, 2, 2), grey);
        assert_eq!(px(&crop, crop_p.height_px - 3, w - 3), grey);
        assert_ne!(px(&full, 2, 2), px(&full, crop_p.height_px - 3, w - 3));
    }

    #[test]
    fn crop_low_is_the_crop_at_a_quarter_resolution() {
        let road = generate(&GeneratorOptions {
            length_m: 300.0,
            ..Default::default()
        })
        .unwrap();
        let track = road.track(Direction::Forward).unwrap();
        let s = track.start_s_m() + 20.0;
        let p = track.expert().at(s);
        let pose = Pose {
            x_m: p.x_m,
            y_m: p.y_m + 0.5,
            yaw_rad: p.heading_rad,
        };
        let full_p = small(RenderMode::Full);
        let low_p = small(RenderMode::CropLow);
        let full = SimCamera::new(&full_p)
            .unwrap()
            .render(&track, &pose, s, 1)
            .to_vec();
        let low = SimCamera::new(&low_p)
            .unwrap()
            .render(&track, &pose, s, 1)
            .to_vec();
        let win = low_p.crop_window();
        let w = low_p.width_px;
        let (mut diff, mut n) = (0.0, 0.0);
        for r in win.rows.clone() {
            for c in win.cols.clone() {
                for k in 0..3 {
                    let i = (r * w + c) * 3 + k;
                    diff += (f64::from(full[i]) - f64::from(low[i])).abs();
                    n += 1.0;
                }
            }
        }
        // the same scene, blockier: a small mean difference
        assert!(diff / n < 12.0, "mean |full - crop_low| {}", diff / n);
        assert!(diff > 0.0);
        let row = 820 * low_p.height_px / 1208;
        // (the grey outside the window would count as road: inside only)
        let inside = |v: &[u8]| -> Vec<u8> {
            // green (not road) outside
            let mut o: Vec<u8> = [0u8, 255, 0].repeat(w);
            o[win.cols.start * 3..win.cols.end * 3]
                .copy_from_slice(&v[(row * w + win.cols.start) * 3..(row * w + win.cols.end) * 3]);
            o
        };
        let (a, b) = (
            road_centroid(&inside(&full), w, 0),
            road_centroid(&inside(&low), w, 0),
        );
        assert!((a - b).abs() < 3.0, "road at column {a} vs {b}");
        assert_eq!(low[..3], [crate::synth::WINDOW_FILL; 3]);
    }
}
