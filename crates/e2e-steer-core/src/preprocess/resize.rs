//! Bilinear resize with OpenCV `cv::resize(..., INTER_LINEAR)` semantics on
//! 8-bit images: half-pixel centres (`src = (dst + 0.5) * in / out - 0.5`),
//! edge clamping, 11-bit fixed-point coefficients rounded as OpenCV rounds
//! them, and the vertical pass of its SIMD kernel (`VResizeLinearVec_32s8u`:
//! `((b0 * (h0 >> 4)) >> 16 + (b1 * (h1 >> 4)) >> 16 + 2) >> 2`).
//!
//! With the reference crop (1320x344 -> 264x68) the horizontal scale is
//! exactly 5, so the horizontal pass picks column `5 x + 2` and only the
//! vertical pass interpolates. Tables are built once; [`LinearResize::run`]
//! does not allocate.

use crate::camera::PixelView;

/// OpenCV's INTER_RESIZE_COEF_BITS.
const COEF_BITS: u32 = 11;
const COEF_SCALE: f32 = (1 << COEF_BITS) as f32;

/// Fixed-point bilinear resize tables for one input and output size.
#[derive(Debug, Clone)]
pub struct LinearResize {
    in_w: usize,
    in_h: usize,
    out_w: usize,
    out_h: usize,
    /// Per output column: the two source columns and their weights.
    xofs: Vec<[usize; 2]>,
    alpha: Vec<[i32; 2]>,
    /// Per output row: the two source rows (clamped) and their weights.
    yofs: Vec<[usize; 2]>,
    beta: Vec<[i32; 2]>,
    /// Horizontal pass results of the two source rows, interleaved RGB.
    h0: Vec<i32>,
    h1: Vec<i32>,
    /// u8 -> f32 / 255, exactly as numpy's float32 division does it.
    to_f32: [f32; 256],
}

/// `saturate_cast<short>(v * INTER_RESIZE_COEF_SCALE)`: round half to even.
fn coef(v: f32) -> i32 {
    (v * COEF_SCALE).round_ties_even() as i32
}

/// OpenCV's source coordinate for `d`: `(float)((d + 0.5) * scale - 0.5)`,
/// split into the floor and the fraction (computed in f32 as OpenCV does).
fn source_coord(d: usize, scale: f64) -> (i64, f32) {
    let f = ((d as f64 + 0.5) * scale - 0.5) as f32;
    let s = f.floor();
    (s as i64, f - s)
}

impl LinearResize {
    /// Tables for resizing `in_w x in_h` to `out_w x out_h` (all > 0).
    pub fn new(in_w: usize, in_h: usize, out_w: usize, out_h: usize) -> Self {
        let scale_x = 1.0 / (out_w as f64 / in_w as f64);
        let scale_y = 1.0 / (out_h as f64 / in_h as f64);
        let mut xofs = Vec::with_capacity(out_w);
        let mut alpha = Vec::with_capacity(out_w);
        for dx in 0..out_w {
            let (mut sx, mut fx) = source_coord(dx, scale_x);
            if sx < 0 {
                sx = 0;
                fx = 0.0;
            }
            if sx >= in_w as i64 - 1 {
                sx = in_w as i64 - 1;
                fx = 0.0;
            }
            let sx = sx as usize;
            xofs.push([sx, (sx + 1).min(in_w - 1)]);
            alpha.push([coef(1.0 - fx), coef(fx)]);
        }
        let mut yofs = Vec::with_capacity(out_h);
        let mut beta = Vec::with_capacity(out_h);
        for dy in 0..out_h {
            let (sy, fy) = source_coord(dy, scale_y);
            let clamp = |v: i64| v.clamp(0, in_h as i64 - 1) as usize;
            yofs.push([clamp(sy), clamp(sy + 1)]);
            beta.push([coef(1.0 - fy), coef(fy)]);
        }
        let mut to_f32 = [0f32; 256];
        for (i, v) in to_f32.iter_mut().enumerate() {
            *v = i as f32 / 255.0;
        }
        Self {
            in_w,
            in_h,
            out_w,
            out_h,
            xofs,
            alpha,
            yofs,
            beta,
            h0: vec![0; out_w * 3],
            h1: vec![0; out_w * 3],
            to_f32,
        }
    }

    pub fn input_size(&self) -> (usize, usize) {
        (self.in_w, self.in_h)
    }
    pub fn output_size(&self) -> (usize, usize) {
        (self.out_w, self.out_h)
    }

    fn hresize(
        xofs: &[[usize; 2]],
        alpha: &[[i32; 2]],
        src: &PixelView<'_>,
        y: usize,
        out: &mut [i32],
    ) {
        let row = src.row(y);
        let bpp = src.bytes_per_pixel();
        let [r, g, b] = src.rgb_offsets();
        // PixelView guarantees r, g, b < bpp and rows of width * bpp bytes;
        // xofs < in_w is checked by run.
        for ((&[x0, x1], &[a0, a1]), o) in xofs.iter().zip(alpha).zip(out.chunks_exact_mut(3)) {
            let p0 = &row[x0 * bpp..x0 * bpp + bpp];
            let p1 = &row[x1 * bpp..x1 * bpp + bpp];
            o[0] = p0[r] as i32 * a0 + p1[r] as i32 * a1;
            o[1] = p0[g] as i32 * a0 + p1[g] as i32 * a1;
            o[2] = p0[b] as i32 * a0 + p1[b] as i32 * a1;
        }
    }

    /// Resizes `src` (must be `in_w x in_h`) into `out` as planar float32
    /// `[3][out_h][out_w]` in RGB order, values `u8 / 255`. Returns `false`
    /// (and writes nothing) on a size mismatch.
    pub fn run(&mut self, src: &PixelView<'_>, out: &mut [f32]) -> bool {
        if src.width() != self.in_w
            || src.height() != self.in_h
            || out.len() != 3 * self.out_w * self.out_h
        {
            return false;
        }
        if self.in_w == self.out_w && self.in_h == self.out_h {
            self.copy(src, out);
        } else {
            self.interpolate(src, out);
        }
        true
    }

    /// Same size in and out: OpenCV copies (`cv::resize` with `dsize ==
    /// ssize`), which is also what the fixed-point passes give (weights
    /// 2048 and 0: `((2048 * (2048 p >> 4)) >> 16 + 2) >> 2 = p`).
    fn copy(&self, src: &PixelView<'_>, out: &mut [f32]) {
        let plane = self.out_w * self.out_h;
        let bpp = src.bytes_per_pixel();
        let [r, g, b] = src.rgb_offsets();
        let (out_r, rest) = out.split_at_mut(plane);
        let (out_g, out_b) = rest.split_at_mut(plane);
        for y in 0..self.out_h {
            let row = src.row(y);
            let base = y * self.out_w;
            let dst = out_r[base..base + self.out_w]
                .iter_mut()
                .zip(&mut out_g[base..base + self.out_w])
                .zip(&mut out_b[base..base + self.out_w]);
            for (((dr, dg), db), p) in dst.zip(row.chunks_exact(bpp)) {
                *dr = self.to_f32[p[r] as usize];
                *dg = self.to_f32[p[g] as usize];
                *db = self.to_f32[p[b] as usize];
            }
        }
    }

    /// The two fixed-point passes.
    fn interpolate(&mut self, src: &PixelView<'_>, out: &mut [f32]) {
        let plane = self.out_w * self.out_h;
        let mut cached = [usize::MAX; 2];
        for dy in 0..self.out_h {
            let [y0, y1] = self.yofs[dy];
            if cached[0] != y0 {
                if cached[1] == y0 {
                    std::mem::swap(&mut self.h0, &mut self.h1);
                    cached[0] = y0;
                    cached[1] = usize::MAX;
                } else {
                    Self::hresize(&self.xofs, &self.alpha, src, y0, &mut self.h0);
                    cached[0] = y0;
                }
            }
            if cached[1] != y1 {
                Self::hresize(&self.xofs, &self.alpha, src, y1, &mut self.h1);
                cached[1] = y1;
            }
            let [b0, b1] = self.beta[dy];
            let base = dy * self.out_w;
            for c in 0..3 {
                let dst = &mut out[c * plane + base..c * plane + base + self.out_w];
                let rows = self.h0[c..]
                    .iter()
                    .step_by(3)
                    .zip(self.h1[c..].iter().step_by(3));
                for (d, (&s0, &s1)) in dst.iter_mut().zip(rows) {
                    let v0 = (b0 * (s0 >> 4)) >> 16;
                    let v1 = (b1 * (s1 >> 4)) >> 16;
                    *d = self.to_f32[((v0 + v1 + 2) >> 2).clamp(0, 255) as usize];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_crop_picks_every_fifth_column_plus_two() {
        let r = LinearResize::new(1320, 344, 264, 68);
        for (dx, (&[x0, _], &[a0, a1])) in r.xofs.iter().zip(&r.alpha).enumerate() {
            assert_eq!((x0, a0, a1), (5 * dx + 2, 2048, 0));
        }
        // Vertical: 344/68 = 5.0588..; first row between source rows 2 and 3.
        assert_eq!(r.yofs[0], [2, 3]);
        assert_eq!(r.yofs[67], [340, 341]);
        for b in &r.beta {
            assert!((2047..=2049).contains(&(b[0] + b[1])), "{b:?}");
        }
    }

    #[test]
    fn constant_image_stays_constant_and_channels_are_rgb() {
        // bgr8 source 40x30 with B=10, G=20, R=30 everywhere.
        let (w, h) = (40, 30);
        let data: Vec<u8> = (0..w * h).flat_map(|_| [10u8, 20, 30]).collect();
        let v = PixelView::from_image(w, h, w * 3, "bgr8", &data).unwrap();
        let mut r = LinearResize::new(w, h, 13, 7);
        let mut out = vec![0f32; 3 * 13 * 7];
        assert!(r.run(&v, &mut out));
        let plane = 13 * 7;
        assert!(out[..plane].iter().all(|&x| x == 30.0 / 255.0));
        assert!(out[plane..2 * plane].iter().all(|&x| x == 20.0 / 255.0));
        assert!(out[2 * plane..].iter().all(|&x| x == 10.0 / 255.0));
        let small = PixelView::from_image(4, 4, 12, "rgb8", &data[..48]).unwrap();
        assert!(!r.run(&small, &mut out));
    }

    #[test]
    fn same_size_copies_what_the_fixed_point_passes_give() {
        // a padded bgra8 image with every byte value, 264x68 (a crop equal
        // to the model's input)
        let (w, h, step) = (264usize, 68usize, 264 * 4 + 12);
        let data: Vec<u8> = (0..step * h)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 7) as u8)
            .collect();
        let v = PixelView::from_image(w, h, step, "bgra8", &data).unwrap();
        let mut r = LinearResize::new(w, h, w, h);
        let (mut copied, mut passes) = (vec![0f32; 3 * w * h], vec![0f32; 3 * w * h]);
        assert!(r.run(&v, &mut copied));
        r.interpolate(&v, &mut passes);
        assert_eq!(copied, passes);
        // the planes are R, G, B of the bgra8 pixels
        let plane = w * h;
        let (x, y) = (17, 40);
        let px = &data[y * step + x * 4..][..4];
        assert_eq!(copied[y * w + x] * 255.0, f32::from(px[2]));
        assert_eq!(copied[plane + y * w + x] * 255.0, f32::from(px[1]));
        assert_eq!(copied[2 * plane + y * w + x] * 255.0, f32::from(px[0]));
        assert!(copied.iter().any(|&c| c > 0.9) && copied.iter().any(|&c| c < 0.1));
    }

    #[test]
    fn upscaling_clamps_at_edges() {
        // 2x1 gradient upscaled to 4x2: OpenCV gives [0, 64, 191, 255] for [0, 255]
        let data = [0u8, 0, 0, 255, 255, 255];
        let v = PixelView::from_image(2, 1, 6, "rgb8", &data).unwrap();
        let mut r = LinearResize::new(2, 1, 4, 2);
        let mut out = vec![0f32; 3 * 8];
        assert!(r.run(&v, &mut out));
        let got: Vec<u8> = out[..4].iter().map(|x| (x * 255.0).round() as u8).collect();
        assert_eq!(got, [0, 64, 191, 255]);
    }
}
