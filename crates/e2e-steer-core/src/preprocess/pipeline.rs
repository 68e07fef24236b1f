//! [`Preprocessor`]: one camera payload in, one NCHW float tensor out, with
//! every buffer allocated once in [`Preprocessor::new`].

use crate::camera::jpeg::{scaled, zune_decode_rgb};
use crate::camera::png::png_decode;
use crate::camera::restart::Band;
use crate::camera::{CompressedFormat, FrameError, JpegDecoderKind, PixelView, TurboDecoder};
use crate::param::ParamError;

use super::banded::{BandWorker, BandedJpeg, InlineWorker};
use super::{LinearResize, PreprocessParams};

/// Owns the decode buffer, the resize tables and the output tensor.
#[derive(Debug)]
pub struct Preprocessor {
    params: PreprocessParams,
    /// Crop of the full-resolution frame -> output.
    exact: LinearResize,
    /// Crop at 1/denom scale -> output (reduced-DCT JPEG paths only).
    reduced: Option<LinearResize>,
    /// Decoded pixels (RGB or RGBA), sized for the whole frame at 4 bytes.
    decoded: Vec<u8>,
    tensor: Vec<f32>,
    turbo: TurboDecoder,
    /// Restart-marker band decoding (see [`super::banded`]).
    banded: BandedJpeg,
}

impl Preprocessor {
    /// Validates `params` and allocates everything the hot path needs.
    /// With `jpeg_threads: 2` the lower half of a restart band is decoded
    /// by an [`InlineWorker`] on this thread; adapters that want it decoded
    /// in parallel use [`Preprocessor::with_band_worker`].
    pub fn new(params: &PreprocessParams) -> Result<Self, PreprocessInitError> {
        let worker = (params.jpeg_threads > 1)
            .then(|| Box::new(InlineWorker::default()) as Box<dyn BandWorker>);
        Self::build(params, worker)
    }

    /// As [`Preprocessor::new`], with `worker` decoding the lower half of
    /// each restart band when `jpeg_threads` is 2 (unused with 1).
    pub fn with_band_worker(
        params: &PreprocessParams,
        worker: Box<dyn BandWorker>,
    ) -> Result<Self, PreprocessInitError> {
        Self::build(params, (params.jpeg_threads > 1).then_some(worker))
    }

    fn build(
        params: &PreprocessParams,
        worker: Option<Box<dyn BandWorker>>,
    ) -> Result<Self, PreprocessInitError> {
        params.validate().map_err(PreprocessInitError::Param)?;
        let p = params;
        let exact = LinearResize::new(
            p.crop_width(),
            p.crop_height(),
            p.output_width,
            p.output_height,
        );
        let d = p.jpeg_decoder.scale_denom();
        let reduced = (d > 1).then(|| {
            LinearResize::new(
                p.crop_width() / d,
                p.crop_height() / d,
                p.output_width,
                p.output_height,
            )
        });
        Ok(Self {
            params: p.clone(),
            exact,
            reduced,
            decoded: vec![0; p.frame_width * p.frame_height * 4],
            tensor: vec![0.0; p.tensor_len()],
            turbo: TurboDecoder::new().map_err(PreprocessInitError::Decoder)?,
            banded: BandedJpeg::new(p.frame_width, p.frame_height, worker)
                .map_err(PreprocessInitError::Decoder)?,
        })
    }

    pub fn params(&self) -> &PreprocessParams {
        &self.params
    }

    /// The last output tensor, `[1, 3, output_height, output_width]`.
    pub fn tensor(&self) -> &[f32] {
        &self.tensor
    }

    fn check_size(&self, width: usize, height: usize) -> Result<(), FrameError> {
        let p = &self.params;
        if width != p.frame_width || height != p.frame_height {
            return Err(FrameError::WrongSize {
                got_width: width,
                got_height: height,
                want_width: p.frame_width,
                want_height: p.frame_height,
            });
        }
        Ok(())
    }

    /// Crops and resizes a full-resolution frame view into the tensor.
    fn resize_full(&mut self, frame: PixelView<'_>) -> Result<&[f32], FrameError> {
        let p = &self.params;
        let crop = frame
            .sub_view(p.crop_left, p.crop_top, p.crop_width(), p.crop_height())
            .ok_or(FrameError::WrongSize {
                got_width: frame.width(),
                got_height: frame.height(),
                want_width: p.frame_width,
                want_height: p.frame_height,
            })?;
        self.exact.run(&crop, &mut self.tensor);
        Ok(&self.tensor)
    }

    /// A `sensor_msgs/Image` payload (`rgb8`, `bgr8`, `rgba8`, `bgra8`;
    /// `step` may include padding).
    pub fn process_raw(
        &mut self,
        width: usize,
        height: usize,
        step: usize,
        encoding: &str,
        data: &[u8],
    ) -> Result<&[f32], FrameError> {
        let view = PixelView::from_image(width, height, step, encoding, data)?;
        self.check_size(width, height)?;
        self.resize_full(view)
    }

    /// A `sensor_msgs/CompressedImage` payload (`format` as ROS writes it).
    pub fn process_compressed(&mut self, format: &str, data: &[u8]) -> Result<&[f32], FrameError> {
        match CompressedFormat::parse(format, data)? {
            CompressedFormat::Jpeg => self.process_jpeg(data),
            CompressedFormat::Png => self.process_png(data),
        }
    }

    /// A file's bytes (JPEG or PNG, recognised by magic bytes).
    pub fn process_encoded(&mut self, data: &[u8]) -> Result<&[f32], FrameError> {
        self.process_compressed("", data)
    }

    /// A ROS `sensor_msgs/Image`.
    pub fn process_image(&mut self, msg: &crate::msgs::Image) -> Result<&[f32], FrameError> {
        self.process_raw(
            msg.width as usize,
            msg.height as usize,
            msg.step as usize,
            &msg.encoding,
            &msg.data,
        )
    }

    /// A ROS `sensor_msgs/CompressedImage`.
    pub fn process_compressed_image(
        &mut self,
        msg: &crate::msgs::CompressedImage,
    ) -> Result<&[f32], FrameError> {
        self.process_compressed(&msg.format, &msg.data)
    }

    pub fn process_png(&mut self, data: &[u8]) -> Result<&[f32], FrameError> {
        let (w, h) = crate::camera::png::png_dimensions(data)?;
        self.check_size(w, h)?;
        let layout = png_decode(data, &mut self.decoded)?;
        let bpp = layout.bytes_per_pixel;
        let decoded = std::mem::take(&mut self.decoded);
        let result = PixelView::in_buffer(w, h, w * bpp, bpp, [0, 1, 2], &decoded)
            .and_then(|view| self.resize_full(view).map(|_| ()));
        self.decoded = decoded;
        result.map(|()| self.tensor.as_slice())
    }

    pub fn process_jpeg(&mut self, data: &[u8]) -> Result<&[f32], FrameError> {
        let kind = self.params.jpeg_decoder;
        let decoded = std::mem::take(&mut self.decoded);
        let result = self.jpeg_into(kind, data, decoded);
        match result {
            Ok(decoded) => {
                self.decoded = decoded;
                Ok(&self.tensor)
            }
            Err((decoded, err)) => {
                self.decoded = decoded;
                Err(err)
            }
        }
    }

    /// Decodes into `buf` (moved out of `self` so views of it can coexist
    /// with `&mut self`), resizes into the tensor, and gives `buf` back.
    #[allow(clippy::result_large_err)]
    fn jpeg_into(
        &mut self,
        kind: JpegDecoderKind,
        data: &[u8],
        mut buf: Vec<u8>,
    ) -> Result<Vec<u8>, (Vec<u8>, FrameError)> {
        macro_rules! tryb {
            ($e:expr) => {
                match $e {
                    Ok(v) => v,
                    Err(e) => return Err((buf, e)),
                }
            };
        }
        let p = self.params.clone_crop();
        match kind {
            JpegDecoderKind::Zune => {
                let (w, h) = tryb!(zune_decode_rgb(data, &mut buf));
                tryb!(self.check_size(w, h));
                let view = tryb!(PixelView::in_buffer(w, h, w * 3, 3, [0, 1, 2], &buf));
                tryb!(self.resize_full(view));
            }
            JpegDecoderKind::Turbojpeg => {
                let hdr = tryb!(self.turbo.header(data));
                tryb!(self.check_size(hdr.width, hdr.height));
                let r = tryb!(self.turbo.decode_rgb(data, 1, None, &mut buf));
                let view = tryb!(PixelView::in_buffer(
                    r.width,
                    r.height,
                    r.width * 3,
                    3,
                    [0, 1, 2],
                    &buf
                ));
                tryb!(self.resize_full(view));
            }
            JpegDecoderKind::TurbojpegCrop
            | JpegDecoderKind::TurbojpegCropHalf
            | JpegDecoderKind::TurbojpegCropQuarter => {
                let d = kind.scale_denom();
                let (x0, x1, y0, y1) = (p.left / d, p.right / d, p.top / d, p.bottom / d);
                // With restart markers, only the band of rows around the
                // crop is decoded (see camera::restart and banded.rs).
                let frame = (self.params.frame_width, self.params.frame_height);
                let crop = (x0, x1, y0, y1);
                let banded = self
                    .banded
                    .decode(&mut self.turbo, data, frame, d, crop, &mut buf);
                let r = match banded {
                    Some(r) => tryb!(r),
                    None => {
                        let hdr = tryb!(self.turbo.header(data));
                        tryb!(self.check_size(hdr.width, hdr.height));
                        let region = TurboDecoder::region_covering(&hdr, d, x0, x1, y0, y1);
                        tryb!(self.turbo.decode_rgb(data, d, Some(region), &mut buf))
                    }
                };
                let view = tryb!(PixelView::in_buffer(
                    r.width,
                    r.height,
                    r.width * 3,
                    3,
                    [0, 1, 2],
                    &buf
                ));
                let (cx, cy) = (x0 - r.x, y0 - r.y);
                let crop =
                    tryb!(view
                        .sub_view(cx, cy, x1 - x0, y1 - y0)
                        .ok_or(FrameError::WrongSize {
                            got_width: self.params.frame_width,
                            got_height: self.params.frame_height,
                            want_width: scaled(self.params.frame_width, d),
                            want_height: scaled(self.params.frame_height, d),
                        }));
                let resize = if d == 1 {
                    &mut self.exact
                } else {
                    self.reduced.as_mut().unwrap_or(&mut self.exact)
                };
                resize.run(&crop, &mut self.tensor);
            }
        }
        Ok(buf)
    }
}

impl Preprocessor {
    /// The restart-marker band the last JPEG was decoded from (`None`: the
    /// whole file up to the crop's bottom was entropy-decoded).
    pub fn last_restart_band(&self) -> Option<Band> {
        self.banded.last_band()
    }
}

/// The crop rectangle, copied out so no borrow of `self` is held.
struct Crop {
    top: usize,
    bottom: usize,
    left: usize,
    right: usize,
}

impl PreprocessParams {
    fn clone_crop(&self) -> Crop {
        Crop {
            top: self.crop_top,
            bottom: self.crop_bottom,
            left: self.crop_left,
            right: self.crop_right,
        }
    }
}

/// Why a [`Preprocessor`] could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PreprocessInitError {
    #[error(transparent)]
    Param(ParamError),
    #[error("JPEG decoder: {0}")]
    Decoder(FrameError),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: usize, h: usize) -> Vec<u8> {
        (0..w * h * 3).map(|i| ((i * 7919) % 251) as u8).collect()
    }

    #[test]
    fn raw_encodings_agree_and_padding_is_ignored() {
        let p = PreprocessParams::default();
        let (w, h) = (p.frame_width, p.frame_height);
        let rgb = frame(w, h);
        let mut pre = Preprocessor::new(&p).unwrap();
        let a = pre.process_raw(w, h, w * 3, "rgb8", &rgb).unwrap().to_vec();
        // Same pixels as bgra8 with 8 bytes of padding per row.
        let step = w * 4 + 8;
        let mut bgra = vec![0u8; step * h];
        for y in 0..h {
            for x in 0..w {
                let s = (y * w + x) * 3;
                let d = y * step + x * 4;
                bgra[d..d + 4].copy_from_slice(&[rgb[s + 2], rgb[s + 1], rgb[s], 255]);
            }
        }
        let b = pre
            .process_raw(w, h, step, "bgra8", &bgra)
            .unwrap()
            .to_vec();
        assert_eq!(a, b);
        assert_eq!(a.len(), 3 * 68 * 264);
    }

    #[test]
    fn bad_frames_are_typed_errors() {
        let p = PreprocessParams::default();
        let mut pre = Preprocessor::new(&p).unwrap();
        let small = frame(640, 480);
        assert!(matches!(
            pre.process_raw(640, 480, 640 * 3, "rgb8", &small),
            Err(FrameError::WrongSize { got_width: 640, .. })
        ));
        assert!(matches!(
            pre.process_raw(640, 480, 100, "rgb8", &small),
            Err(FrameError::BadStep { .. })
        ));
        assert!(matches!(
            pre.process_raw(640, 480, 640 * 3, "yuv422", &small),
            Err(FrameError::UnknownEncoding(_))
        ));
        assert!(matches!(
            pre.process_compressed("jpeg", &small[..1000]),
            Err(FrameError::Corrupt { .. })
        ));
        assert!(matches!(
            pre.process_compressed("tiff", &small),
            Err(FrameError::UnknownFormat(_))
        ));
    }

    /// A frame with restart markers: the crop paths decode only the band
    /// around the crop, and give exactly the tensor of the full decode.
    #[test]
    fn restart_bands_give_the_full_decode_tensor() {
        let png = std::fs::read(crate::repo_root().join("tests/data/frames/straight.png")).unwrap();
        let (w, h) = crate::camera::png::png_dimensions(&png).unwrap();
        let mut rgba = vec![0u8; w * h * 4];
        let layout = png_decode(&png, &mut rgba).unwrap();
        let bpp = layout.bytes_per_pixel;
        let rgb: Vec<u8> = rgba[..w * h * bpp]
            .chunks_exact(bpp)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        // A pattern whose colour changes from row to row, so that a cut
        // without margin (chroma upsampling without its neighbour) shows.
        let pattern: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                [
                    (x * 3 + y * 29) as u8,
                    ((y * 37) ^ x) as u8,
                    (x * y / 5) as u8,
                ]
            })
            .collect();
        for rgb in [rgb, pattern] {
            check_restart_bands(&rgb, w, h);
        }
    }

    fn check_restart_bands(rgb: &[u8], w: usize, h: usize) {
        use crate::camera::restart::tests::encode_with_restarts;
        let frame = |kind| PreprocessParams {
            jpeg_decoder: kind,
            ..PreprocessParams::default()
        };
        let threads = |kind, jpeg_threads| PreprocessParams {
            jpeg_threads,
            ..frame(kind)
        };
        // Restart markers change only the entropy coding, not the DCT
        // coefficients: the same pixels without them are the reference.
        let plain = encode_with_restarts(rgb, w, h, false, 0);
        let mut full = Preprocessor::new(&frame(JpegDecoderKind::Turbojpeg)).unwrap();
        let full = full.process_jpeg(&plain).unwrap().to_vec();
        // One marker per MCU row (120 MCUs), per half row, and every 7 MCUs
        // (a row boundary only every 7 MCU rows).
        for (blocks, first_row) in [(120, 496), (60, 496), (7, 448)] {
            let jpeg = encode_with_restarts(rgb, w, h, false, blocks);
            for kind in [
                JpegDecoderKind::TurbojpegCrop,
                JpegDecoderKind::TurbojpegCropHalf,
                JpegDecoderKind::TurbojpegCropQuarter,
            ] {
                let mut reference = Preprocessor::new(&frame(kind)).unwrap();
                let want = reference.process_jpeg(&plain).unwrap().to_vec();
                assert_eq!(reference.last_restart_band(), None);
                for n in [1, 2] {
                    let mut pre = Preprocessor::new(&threads(kind, n)).unwrap();
                    for _ in 0..2 {
                        let ours = pre.process_jpeg(&jpeg).unwrap().to_vec();
                        let band = pre.last_restart_band().expect("banded decode");
                        assert_eq!(band.first_row, first_row, "{blocks} MCUs");
                        assert!(band.first_row + band.rows < h);
                        assert!(ours == want, "{blocks} MCUs, {kind:?}, {n} threads");
                    }
                    // A frame without restart markers after one with them.
                    assert!(pre.process_jpeg(&plain).unwrap() == want.as_slice());
                    assert_eq!(pre.last_restart_band(), None, "{kind:?}");
                }
                let mut pre = Preprocessor::new(&frame(kind)).unwrap();
                let ours = pre.process_jpeg(&jpeg).unwrap().to_vec();
                if kind == JpegDecoderKind::TurbojpegCrop {
                    assert!(ours == full, "{blocks} MCUs: crop vs full decode");
                }
            }
        }
    }

    #[test]
    fn invalid_params_are_rejected_at_construction() {
        let p = PreprocessParams {
            crop_bottom: 2000,
            ..PreprocessParams::default()
        };
        match Preprocessor::new(&p) {
            Err(PreprocessInitError::Param(e)) => assert_eq!(e.key, "crop_bottom"),
            other => panic!("{other:?}"),
        }
    }
}
