//! Pre-processing parameters (a section of the node's parameters file).

use serde::{Deserialize, Serialize};

use crate::camera::JpegDecoderKind;
use crate::param::ParamError;

/// Where to crop, what to resize to, and how to decode JPEG.
/// Crop bounds are half-open: rows `crop_top..crop_bottom`, columns
/// `crop_left..crop_right` of the full frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PreprocessParams {
    /// Expected camera frame size; other sizes are rejected per frame.
    pub frame_width: usize,
    pub frame_height: usize,
    pub crop_top: usize,
    pub crop_bottom: usize,
    pub crop_left: usize,
    pub crop_right: usize,
    /// Model input size (the tensor is `[1, 3, output_height, output_width]`).
    pub output_width: usize,
    pub output_height: usize,
    /// JPEG decoder; see `docs/performance.md` for the figures behind the default.
    pub jpeg_decoder: JpegDecoderKind,
    /// Threads for a JPEG with restart markers (1 or 2): with 2, a helper
    /// thread decodes the lower half of the crop's band. No effect on
    /// files without restart markers; the pixels are the same either way.
    pub jpeg_threads: usize,
}

impl Default for PreprocessParams {
    fn default() -> Self {
        Self {
            frame_width: 1920,
            frame_height: 1208,
            crop_top: 520,
            crop_bottom: 864,
            crop_left: 300,
            crop_right: 1620,
            output_width: 264,
            output_height: 68,
            jpeg_decoder: JpegDecoderKind::default(),
            jpeg_threads: 1,
        }
    }
}

impl PreprocessParams {
    /// Checks the values; the error names the offending key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |key: &str, reason: String| Err(ParamError::new(key, reason));
        if self.frame_width == 0 || self.frame_width > 16384 {
            return bad(
                "frame_width",
                format!("{} is not in 1..=16384", self.frame_width),
            );
        }
        if self.frame_height == 0 || self.frame_height > 16384 {
            return bad(
                "frame_height",
                format!("{} is not in 1..=16384", self.frame_height),
            );
        }
        if self.crop_top >= self.crop_bottom {
            return bad(
                "crop_top",
                format!(
                    "{} must be below crop_bottom {}",
                    self.crop_top, self.crop_bottom
                ),
            );
        }
        if self.crop_bottom > self.frame_height {
            return bad(
                "crop_bottom",
                format!(
                    "{} is beyond frame_height {}",
                    self.crop_bottom, self.frame_height
                ),
            );
        }
        if self.crop_left >= self.crop_right {
            return bad(
                "crop_left",
                format!(
                    "{} must be left of crop_right {}",
                    self.crop_left, self.crop_right
                ),
            );
        }
        if self.crop_right > self.frame_width {
            return bad(
                "crop_right",
                format!(
                    "{} is beyond frame_width {}",
                    self.crop_right, self.frame_width
                ),
            );
        }
        if self.output_width == 0 || self.output_width > 4096 {
            return bad(
                "output_width",
                format!("{} is not in 1..=4096", self.output_width),
            );
        }
        if self.output_height == 0 || self.output_height > 4096 {
            return bad(
                "output_height",
                format!("{} is not in 1..=4096", self.output_height),
            );
        }
        if !(1..=2).contains(&self.jpeg_threads) {
            return bad(
                "jpeg_threads",
                format!("{} is not in 1..=2", self.jpeg_threads),
            );
        }
        let d = self.jpeg_decoder.scale_denom();
        if d > 1
            && [
                self.crop_top,
                self.crop_bottom,
                self.crop_left,
                self.crop_right,
            ]
            .iter()
            .any(|v| v % d != 0)
        {
            return bad(
                "jpeg_decoder",
                format!(
                    "{} decodes at 1/{d} scale and needs crop bounds divisible by {d}",
                    self.jpeg_decoder.name()
                ),
            );
        }
        Ok(())
    }

    pub fn crop_width(&self) -> usize {
        self.crop_right - self.crop_left
    }
    pub fn crop_height(&self) -> usize {
        self.crop_bottom - self.crop_top
    }
    /// Number of f32 in the output tensor.
    pub fn tensor_len(&self) -> usize {
        3 * self.output_width * self.output_height
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_reference_and_valid() {
        let p = PreprocessParams::default();
        p.validate().unwrap();
        assert_eq!((p.crop_width(), p.crop_height()), (1320, 344));
        assert_eq!(p.tensor_len(), 3 * 68 * 264);
    }

    #[test]
    fn bad_values_name_their_key() {
        type Edit = Box<dyn Fn(&mut PreprocessParams)>;
        let cases: Vec<(&str, Edit)> = vec![
            ("crop_top", Box::new(|p| p.crop_top = 900)),
            ("crop_bottom", Box::new(|p| p.crop_bottom = 1300)),
            ("crop_left", Box::new(|p| p.crop_left = 1620)),
            ("crop_right", Box::new(|p| p.crop_right = 2000)),
            ("output_width", Box::new(|p| p.output_width = 0)),
            ("frame_height", Box::new(|p| p.frame_height = 0)),
            ("jpeg_threads", Box::new(|p| p.jpeg_threads = 0)),
            ("jpeg_threads", Box::new(|p| p.jpeg_threads = 3)),
            (
                "jpeg_decoder",
                Box::new(|p| {
                    p.crop_left = 301;
                    p.jpeg_decoder = JpegDecoderKind::TurbojpegCropQuarter
                }),
            ),
        ];
        for (key, f) in cases {
            let mut p = PreprocessParams::default();
            f(&mut p);
            let err = p.validate().unwrap_err();
            assert_eq!(err.key, key, "{err}");
        }
    }
}
