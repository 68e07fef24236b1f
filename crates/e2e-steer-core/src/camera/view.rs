//! A validated, borrowed view of 8-bit colour pixels.

use super::{FrameError, PixelEncoding};

/// Borrowed pixels: `height` rows of `stride` bytes, each row holding `width`
/// pixels of `bytes_per_pixel` bytes; red, green and blue at `rgb_offsets`.
#[derive(Debug, Clone, Copy)]
pub struct PixelView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
    bytes_per_pixel: usize,
    rgb_offsets: [usize; 3],
}

impl<'a> PixelView<'a> {
    /// A `sensor_msgs/Image`-style buffer: checks the encoding, that `step`
    /// holds a row, and that `data` is exactly `step * height` bytes.
    pub fn from_image(
        width: usize,
        height: usize,
        step: usize,
        encoding: &str,
        data: &'a [u8],
    ) -> Result<Self, FrameError> {
        let enc = PixelEncoding::parse(encoding)?;
        Self::new(
            width,
            height,
            step,
            enc.bytes_per_pixel(),
            enc.rgb_offsets(),
            data,
        )
    }

    /// A general view; checks the stride and the data length.
    pub fn new(
        width: usize,
        height: usize,
        stride: usize,
        bytes_per_pixel: usize,
        rgb_offsets: [usize; 3],
        data: &'a [u8],
    ) -> Result<Self, FrameError> {
        let row = width.saturating_mul(bytes_per_pixel);
        if stride < row || rgb_offsets.iter().any(|&o| o >= bytes_per_pixel) {
            return Err(FrameError::BadStep {
                step: stride,
                width,
                bytes_per_pixel,
            });
        }
        let want = stride.saturating_mul(height);
        if data.len() != want {
            return Err(FrameError::DataLength {
                got: data.len(),
                want,
                step: stride,
                height,
            });
        }
        Ok(Self {
            data,
            width,
            height,
            stride,
            bytes_per_pixel,
            rgb_offsets,
        })
    }

    /// A view into a decode buffer that may be longer than the image.
    pub(crate) fn in_buffer(
        width: usize,
        height: usize,
        stride: usize,
        bytes_per_pixel: usize,
        rgb_offsets: [usize; 3],
        buffer: &'a [u8],
    ) -> Result<Self, FrameError> {
        let need = stride * height;
        let data = buffer.get(..need).ok_or(FrameError::BufferTooSmall {
            have: buffer.len(),
            need,
        })?;
        Self::new(width, height, stride, bytes_per_pixel, rgb_offsets, data)
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn stride(&self) -> usize {
        self.stride
    }
    pub fn bytes_per_pixel(&self) -> usize {
        self.bytes_per_pixel
    }
    pub fn rgb_offsets(&self) -> [usize; 3] {
        self.rgb_offsets
    }

    /// Row `y` (its first `width * bytes_per_pixel` bytes). `y < height`.
    #[inline]
    pub fn row(&self, y: usize) -> &'a [u8] {
        let start = y * self.stride;
        &self.data[start..start + self.width * self.bytes_per_pixel]
    }

    /// The rectangle `x0..x0+w`, `y0..y0+h`, or `None` if it does not fit.
    pub fn sub_view(&self, x0: usize, y0: usize, w: usize, h: usize) -> Option<Self> {
        if w == 0 || h == 0 || x0 + w > self.width || y0 + h > self.height {
            return None;
        }
        let start = y0 * self.stride + x0 * self.bytes_per_pixel;
        let end = (y0 + h - 1) * self.stride + (x0 + w) * self.bytes_per_pixel;
        Some(Self {
            data: &self.data[start..end],
            width: w,
            height: h,
            stride: self.stride,
            bytes_per_pixel: self.bytes_per_pixel,
            rgb_offsets: self.rgb_offsets,
        })
    }

    /// Red, green, blue of pixel (`x`, `y`).
    #[inline]
    pub fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let p = y * self.stride + x * self.bytes_per_pixel;
        let [r, g, b] = self.rgb_offsets;
        [self.data[p + r], self.data[p + g], self.data[p + b]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_padding_is_honoured() {
        // 2x2 bgr8 with 2 bytes of padding per row.
        let data = [1, 2, 3, 4, 5, 6, 0, 0, 7, 8, 9, 10, 11, 12, 0, 0];
        let v = PixelView::from_image(2, 2, 8, "bgr8", &data).unwrap();
        assert_eq!(v.rgb(0, 0), [3, 2, 1]);
        assert_eq!(v.rgb(1, 1), [12, 11, 10]);
        let s = v.sub_view(1, 1, 1, 1).unwrap();
        assert_eq!(s.rgb(0, 0), [12, 11, 10]);
        assert!(v.sub_view(1, 1, 2, 1).is_none());
    }

    #[test]
    fn bad_step_and_length_are_errors() {
        let data = [0u8; 12];
        assert!(matches!(
            PixelView::from_image(2, 2, 5, "rgb8", &data),
            Err(FrameError::BadStep { step: 5, .. })
        ));
        assert!(matches!(
            PixelView::from_image(2, 2, 6, "rgb8", &data[..11]),
            Err(FrameError::DataLength {
                got: 11,
                want: 12,
                ..
            })
        ));
        assert!(matches!(
            PixelView::from_image(2, 2, 6, "mono8", &data),
            Err(FrameError::UnknownEncoding(_))
        ));
        let rgba = [0u8; 16];
        let v = PixelView::from_image(2, 2, 8, "rgba8", &rgba).unwrap();
        assert_eq!(v.bytes_per_pixel(), 4);
    }
}
