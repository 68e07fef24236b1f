//! PNG decoding (through the `image` crate) into a caller-owned buffer.

use image::ImageDecoder;

use super::FrameError;

/// A decoded PNG's layout inside the caller's buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PngLayout {
    pub width: usize,
    pub height: usize,
    /// 3 (RGB8) or 4 (RGBA8).
    pub bytes_per_pixel: usize,
}

/// Reads the PNG header only.
pub fn png_dimensions(data: &[u8]) -> Result<(usize, usize), FrameError> {
    let dec = decoder(data)?;
    let (w, h) = dec.dimensions();
    Ok((w as usize, h as usize))
}

fn decoder(
    data: &[u8],
) -> Result<image::codecs::png::PngDecoder<std::io::Cursor<&[u8]>>, FrameError> {
    image::codecs::png::PngDecoder::new(std::io::Cursor::new(data)).map_err(|e| {
        FrameError::Corrupt {
            format: "png",
            reason: e.to_string(),
        }
    })
}

/// Decodes an 8-bit RGB or RGBA PNG into `out`. Other colour types
/// (grey, 16-bit) are rejected with [`FrameError::Unsupported`].
pub fn png_decode(data: &[u8], out: &mut [u8]) -> Result<PngLayout, FrameError> {
    let dec = decoder(data)?;
    let (w, h) = dec.dimensions();
    let bytes_per_pixel = match dec.color_type() {
        image::ColorType::Rgb8 => 3,
        image::ColorType::Rgba8 => 4,
        other => {
            return Err(FrameError::Unsupported {
                format: "png",
                what: format!("colour type {other:?} (expected 8-bit RGB or RGBA)"),
            })
        }
    };
    let need = dec.total_bytes() as usize;
    let have = out.len();
    let buf = out
        .get_mut(..need)
        .ok_or(FrameError::BufferTooSmall { have, need })?;
    dec.read_image(buf).map_err(|e| FrameError::Corrupt {
        format: "png",
        reason: e.to_string(),
    })?;
    Ok(PngLayout {
        width: w as usize,
        height: h as usize,
        bytes_per_pixel,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encode(w: u32, h: u32, color: image::ExtendedColorType, px: &[u8]) -> Vec<u8> {
        use image::ImageEncoder;
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(px, w, h, color)
            .unwrap();
        out
    }

    #[test]
    fn rgb_and_rgba_decode_grey_is_rejected() {
        let px: Vec<u8> = (0..4 * 3 * 2).map(|i| i as u8).collect();
        let png = encode(4, 2, image::ExtendedColorType::Rgb8, &px);
        let mut out = vec![0u8; 64];
        let l = png_decode(&png, &mut out).unwrap();
        assert_eq!((l.width, l.height, l.bytes_per_pixel), (4, 2, 3));
        assert_eq!(&out[..24], &px[..]);
        let rgba: Vec<u8> = (0..4 * 4 * 2).map(|i| i as u8).collect();
        let png = encode(4, 2, image::ExtendedColorType::Rgba8, &rgba);
        assert_eq!(png_decode(&png, &mut out).unwrap().bytes_per_pixel, 4);
        let grey = encode(4, 2, image::ExtendedColorType::L8, &[0u8; 8]);
        assert!(matches!(
            png_decode(&grey, &mut out),
            Err(FrameError::Unsupported { .. })
        ));
        assert!(matches!(
            png_decode(&png[..png.len() - 20], &mut out),
            Err(FrameError::Corrupt { .. })
        ));
        assert!(png_decode(b"\x89PNG garbage", &mut out).is_err());
    }
}
