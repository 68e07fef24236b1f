//! JPEG decoding: libjpeg-turbo 3 (TurboJPEG API, with DCT scaling and
//! partial decompression of a crop) and zune-jpeg (through the `image` crate)
//! for comparison.
//!
//! The TurboJPEG handle is driven through `turbojpeg::raw` directly because
//! the safe wrapper does not expose `tj3SetCroppingRegion`.

use std::ffi::CStr;
use std::ptr::NonNull;

use serde::{Deserialize, Serialize};
use turbojpeg::raw;

use super::FrameError;

/// Which JPEG decoder (and which part of the frame it decodes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JpegDecoderKind {
    /// libjpeg-turbo, whole frame at full resolution (the reference path).
    Turbojpeg,
    /// libjpeg-turbo, full resolution, only the crop rectangle (rounded out to
    /// the iMCU grid) is decompressed. Same pixels as `turbojpeg` inside the
    /// crop (checked by tests).
    #[default]
    TurbojpegCrop,
    /// libjpeg-turbo, crop at 1/2 DCT scale, then resized. Not pixel-exact.
    TurbojpegCropHalf,
    /// libjpeg-turbo, crop at 1/4 DCT scale, then resized. Not pixel-exact.
    TurbojpegCropQuarter,
    /// zune-jpeg (pure Rust, through the `image` crate), whole frame.
    Zune,
}

impl JpegDecoderKind {
    /// The DCT scale denominator (1, 2 or 4).
    pub const fn scale_denom(self) -> usize {
        match self {
            Self::TurbojpegCropHalf => 2,
            Self::TurbojpegCropQuarter => 4,
            _ => 1,
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            Self::Turbojpeg => "turbojpeg",
            Self::TurbojpegCrop => "turbojpeg_crop",
            Self::TurbojpegCropHalf => "turbojpeg_crop_half",
            Self::TurbojpegCropQuarter => "turbojpeg_crop_quarter",
            Self::Zune => "zune",
        }
    }

    pub const ALL: [Self; 5] = [
        Self::Turbojpeg,
        Self::TurbojpegCrop,
        Self::TurbojpegCropHalf,
        Self::TurbojpegCropQuarter,
        Self::Zune,
    ];
}

/// What the JPEG header says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JpegHeader {
    pub width: usize,
    pub height: usize,
    /// Width of one iMCU in full-resolution pixels (8 or 16 or 32).
    pub mcu_width: usize,
}

/// The rectangle to decompress, in scaled pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecodeRegion {
    pub x: usize,
    pub y: usize,
    pub width: usize,
    pub height: usize,
}

/// A reusable libjpeg-turbo decompressor (one `tjhandle`).
#[derive(Debug)]
pub struct TurboDecoder {
    handle: NonNull<libc::c_void>,
}

// SAFETY: a TurboJPEG handle may be used from any thread, one at a time; we
// only hand out `&mut self` access.
unsafe impl Send for TurboDecoder {}

fn corrupt(reason: String) -> FrameError {
    FrameError::Corrupt {
        format: "jpeg",
        reason,
    }
}

/// `tjMCUWidth` of turbojpeg.h (a `static` in the header, so not linkable),
/// indexed by TJSAMP: 444, 422, 420, GRAY, 440, 411, 441.
const MCU_WIDTH: [usize; 7] = [8, 16, 16, 8, 8, 32, 8];

/// `TJSCALED`: a dimension scaled by 1/denom, rounded up.
pub const fn scaled(dim: usize, denom: usize) -> usize {
    dim.div_ceil(denom)
}

impl TurboDecoder {
    pub fn new() -> Result<Self, FrameError> {
        // SAFETY: plain constructor; null is checked.
        let ptr = unsafe { raw::tj3Init(raw::TJINIT_TJINIT_DECOMPRESS as libc::c_int) };
        let handle = NonNull::new(ptr).ok_or_else(|| FrameError::Unsupported {
            format: "jpeg",
            what: "libjpeg-turbo failed to initialise a decompressor".into(),
        })?;
        Ok(Self { handle })
    }

    fn error(&mut self) -> FrameError {
        // SAFETY: the handle is valid; the string is owned by it and copied.
        let msg = unsafe { CStr::from_ptr(raw::tj3GetErrorStr(self.handle.as_ptr())) };
        corrupt(msg.to_string_lossy().into_owned())
    }

    /// Reads the header (dimensions and subsampling) of `data`.
    pub fn header(&mut self, data: &[u8]) -> Result<JpegHeader, FrameError> {
        if data.is_empty() {
            return Err(corrupt("empty payload".into()));
        }
        let h = self.handle.as_ptr();
        // SAFETY: valid handle, pointer/length of a live slice.
        let rc = unsafe { raw::tj3DecompressHeader(h, data.as_ptr(), data.len() as _) };
        if rc != 0 {
            // libjpeg leaves the handle mid-header after a failed read; the
            // next read would then report no image. Start over (error path).
            let err = self.error();
            self.reset()?;
            return Err(err);
        }
        // SAFETY: valid handle; tj3Get only reads parameters.
        let (w, hgt, subsamp) = unsafe {
            (
                raw::tj3Get(h, raw::TJPARAM_TJPARAM_JPEGWIDTH as libc::c_int),
                raw::tj3Get(h, raw::TJPARAM_TJPARAM_JPEGHEIGHT as libc::c_int),
                raw::tj3Get(h, raw::TJPARAM_TJPARAM_SUBSAMP as libc::c_int),
            )
        };
        if w <= 0 || hgt <= 0 {
            self.reset()?;
            return Err(corrupt(format!("header gives size {w}x{hgt}")));
        }
        let mcu_width = match usize::try_from(subsamp) {
            Ok(i) if i < MCU_WIDTH.len() => MCU_WIDTH[i],
            _ => {
                return Err(FrameError::Unsupported {
                    format: "jpeg",
                    what: "unknown chroma subsampling".into(),
                })
            }
        };
        Ok(JpegHeader {
            width: w as usize,
            height: hgt as usize,
            mcu_width,
        })
    }

    /// The smallest decodable region (left edge on the scaled iMCU grid) that
    /// covers `x0..x1`, `y0..y1` of the image scaled by 1/`denom`.
    pub fn region_covering(
        header: &JpegHeader,
        denom: usize,
        x0: usize,
        x1: usize,
        y0: usize,
        y1: usize,
    ) -> DecodeRegion {
        // One iMCU of margin on every side (where the image allows): at the
        // edges of a partial decode libjpeg-turbo's smooth chroma upsampling
        // lacks its neighbours and the outermost pixels can differ by 1.
        let mcu = scaled(header.mcu_width, denom).max(1);
        let margin_y = scaled(16, denom);
        let (sw, sh) = (scaled(header.width, denom), scaled(header.height, denom));
        let x = (x0 / mcu * mcu).saturating_sub(mcu);
        let right = (x1.div_ceil(mcu) * mcu + mcu).min(sw).max(x1);
        let y = y0.saturating_sub(margin_y);
        let bottom = (y1 + margin_y).min(sh).max(y1);
        DecodeRegion {
            x,
            y,
            width: right - x,
            height: bottom - y,
        }
    }

    /// Decodes RGB8 into `out` (rows of `region.width * 3` bytes). `header`
    /// must be the one just read from `data`. `region: None` decodes the
    /// whole (scaled) image.
    pub fn decode_rgb(
        &mut self,
        data: &[u8],
        denom: usize,
        region: Option<DecodeRegion>,
        out: &mut [u8],
    ) -> Result<DecodeRegion, FrameError> {
        let header = self.header(data)?;
        let (sw, sh) = (scaled(header.width, denom), scaled(header.height, denom));
        let region = region.unwrap_or(DecodeRegion {
            x: 0,
            y: 0,
            width: sw,
            height: sh,
        });
        if region.x + region.width > sw || region.y + region.height > sh {
            return Err(FrameError::WrongSize {
                got_width: header.width,
                got_height: header.height,
                want_width: (region.x + region.width) * denom,
                want_height: (region.y + region.height) * denom,
            });
        }
        let need = region.width * region.height * 3;
        if out.len() < need {
            return Err(FrameError::BufferTooSmall {
                have: out.len(),
                need,
            });
        }
        let h = self.handle.as_ptr();
        let full = region.x == 0 && region.y == 0 && region.width == sw && region.height == sh;
        let tj_region = if full {
            raw::tjregion {
                x: 0,
                y: 0,
                w: 0,
                h: 0,
            }
        } else {
            raw::tjregion {
                x: region.x as libc::c_int,
                y: region.y as libc::c_int,
                w: region.width as libc::c_int,
                h: region.height as libc::c_int,
            }
        };
        let sf = raw::tjscalingfactor {
            num: 1,
            denom: denom as libc::c_int,
        };
        // SAFETY: valid handle; the header was read above (required by
        // tj3SetCroppingRegion); `out` holds at least height rows of
        // `width * 3` bytes, which is what tj3Decompress8 writes with this
        // pitch for the cropped size.
        unsafe {
            if raw::tj3SetScalingFactor(h, sf) != 0 {
                return Err(self.error());
            }
            if raw::tj3SetCroppingRegion(h, tj_region) != 0 {
                return Err(self.error());
            }
            let rc = raw::tj3Decompress8(
                h,
                data.as_ptr(),
                data.len() as _,
                out.as_mut_ptr(),
                (region.width * 3) as libc::c_int,
                raw::TJPF_TJPF_RGB as libc::c_int,
            );
            if rc != 0 {
                let err = self.error();
                // As for headers: never reuse a handle after a failure.
                self.reset()?;
                return Err(err);
            }
        }
        Ok(region)
    }

    fn reset(&mut self) -> Result<(), FrameError> {
        let fresh = Self::new()?;
        *self = fresh;
        Ok(())
    }
}

impl Drop for TurboDecoder {
    fn drop(&mut self) {
        // SAFETY: the handle was created by tj3Init and is destroyed once.
        unsafe { raw::tj3Destroy(self.handle.as_ptr()) }
    }
}

/// Decodes a whole JPEG to RGB8 with zune-jpeg (through `image`). Returns
/// (width, height). Allocates internally (the `image` wrapper copies input).
pub fn zune_decode_rgb(data: &[u8], out: &mut [u8]) -> Result<(usize, usize), FrameError> {
    use image::ImageDecoder;
    let dec = image::codecs::jpeg::JpegDecoder::new(std::io::Cursor::new(data))
        .map_err(|e| corrupt(e.to_string()))?;
    let (w, h) = dec.dimensions();
    if dec.color_type() != image::ColorType::Rgb8 {
        return Err(FrameError::Unsupported {
            format: "jpeg",
            what: format!("zune decodes this file as {:?}, not RGB", dec.color_type()),
        });
    }
    let need = dec.total_bytes() as usize;
    let have = out.len();
    let buf = out
        .get_mut(..need)
        .ok_or(FrameError::BufferTooSmall { have, need })?;
    dec.read_image(buf).map_err(|e| corrupt(e.to_string()))?;
    Ok((w as usize, h as usize))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_jpeg(w: usize, h: usize) -> Vec<u8> {
        let mut img = turbojpeg::Image {
            pixels: vec![0u8; w * h * 3],
            width: w,
            pitch: w * 3,
            height: h,
            format: turbojpeg::PixelFormat::RGB,
        };
        for y in 0..h {
            for x in 0..w {
                let p = (y * w + x) * 3;
                img.pixels[p] = (x * 255 / w) as u8;
                img.pixels[p + 1] = (y * 255 / h) as u8;
                img.pixels[p + 2] = ((x + y) % 256) as u8;
            }
        }
        turbojpeg::compress(img.as_deref(), 90, turbojpeg::Subsamp::Sub2x2)
            .unwrap()
            .to_vec()
    }

    #[test]
    fn crop_decode_matches_full_decode_inside_the_crop() {
        let (w, h) = (320, 200);
        let jpeg = test_jpeg(w, h);
        let mut dec = TurboDecoder::new().unwrap();
        let hdr = dec.header(&jpeg).unwrap();
        assert_eq!((hdr.width, hdr.height, hdr.mcu_width), (w, h, 16));
        let mut full = vec![0u8; w * h * 3];
        dec.decode_rgb(&jpeg, 1, None, &mut full).unwrap();
        let region = TurboDecoder::region_covering(&hdr, 1, 50, 270, 86, 172);
        assert_eq!(region.x, 32);
        let mut crop = vec![0u8; w * h * 3];
        dec.decode_rgb(&jpeg, 1, Some(region), &mut crop).unwrap();
        for y in 86..172 {
            for x in 50..270 {
                for c in 0..3 {
                    let a = full[(y * w + x) * 3 + c];
                    let b = crop[((y - region.y) * region.width + x - region.x) * 3 + c];
                    assert_eq!(a, b, "pixel ({x},{y}) channel {c}");
                }
            }
        }
        // Reusing the handle for a full decode after a crop still works.
        let mut again = vec![0u8; w * h * 3];
        dec.decode_rgb(&jpeg, 1, None, &mut again).unwrap();
        assert_eq!(again, full);
    }

    #[test]
    fn zune_and_turbo_agree_closely() {
        let (w, h) = (160, 120);
        let jpeg = test_jpeg(w, h);
        let mut a = vec![0u8; w * h * 3];
        let mut b = vec![0u8; w * h * 3];
        TurboDecoder::new()
            .unwrap()
            .decode_rgb(&jpeg, 1, None, &mut a)
            .unwrap();
        assert_eq!(zune_decode_rgb(&jpeg, &mut b).unwrap(), (w, h));
        let max = a.iter().zip(&b).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
        assert!(max <= 8, "zune vs turbo max diff {max}");
    }

    #[test]
    fn corrupt_and_truncated_payloads_are_errors() {
        let jpeg = test_jpeg(64, 64);
        let mut dec = TurboDecoder::new().unwrap();
        let mut out = vec![0u8; 64 * 64 * 3];
        assert!(matches!(dec.header(&[]), Err(FrameError::Corrupt { .. })));
        assert!(matches!(
            dec.decode_rgb(b"not a jpeg at all", 1, None, &mut out),
            Err(FrameError::Corrupt { .. })
        ));
        let truncated = &jpeg[..jpeg.len() / 2];
        assert!(matches!(
            dec.decode_rgb(truncated, 1, None, &mut out),
            Err(FrameError::Corrupt { .. })
        ));
        assert!(zune_decode_rgb(b"garbage", &mut out).is_err());
        let mut small = vec![0u8; 10];
        let r = dec.decode_rgb(&jpeg, 1, None, &mut small);
        assert!(matches!(r, Err(FrameError::BufferTooSmall { .. })), "{r:?}");
        // And the handle is still usable afterwards.
        dec.decode_rgb(&jpeg, 1, None, &mut out).unwrap();
    }
}
