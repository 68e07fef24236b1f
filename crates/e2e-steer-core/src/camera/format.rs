//! Pixel encodings of `sensor_msgs/Image` and formats of
//! `sensor_msgs/CompressedImage`.

use super::FrameError;

/// 8-bit colour encodings of `sensor_msgs/Image` we accept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelEncoding {
    Rgb8,
    Bgr8,
    Rgba8,
    Bgra8,
}

impl PixelEncoding {
    /// Parses a ROS encoding string (`sensor_msgs/image_encodings`), case-insensitively.
    pub fn parse(encoding: &str) -> Result<Self, FrameError> {
        let e = encoding.trim();
        if e.eq_ignore_ascii_case("rgb8") {
            Ok(Self::Rgb8)
        } else if e.eq_ignore_ascii_case("bgr8") {
            Ok(Self::Bgr8)
        } else if e.eq_ignore_ascii_case("rgba8") {
            Ok(Self::Rgba8)
        } else if e.eq_ignore_ascii_case("bgra8") {
            Ok(Self::Bgra8)
        } else {
            Err(FrameError::UnknownEncoding(encoding.to_owned()))
        }
    }

    pub const fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Rgba8 | Self::Bgra8 => 4,
        }
    }

    /// Byte offsets of red, green and blue inside one pixel.
    pub const fn rgb_offsets(self) -> [usize; 3] {
        match self {
            Self::Rgb8 | Self::Rgba8 => [0, 1, 2],
            Self::Bgr8 | Self::Bgra8 => [2, 1, 0],
        }
    }
}

/// Payload format of a `sensor_msgs/CompressedImage`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompressedFormat {
    Jpeg,
    Png,
}

impl CompressedFormat {
    /// Parses the `format` field. ROS publishers write `jpeg`, `png`, or the
    /// image_transport form `"rgb8; jpeg compressed bgr8"`. An empty field is
    /// resolved from the payload's magic bytes. Depth images
    /// (`compressedDepth`) are rejected.
    pub fn parse(format: &str, data: &[u8]) -> Result<Self, FrameError> {
        let unknown = || FrameError::UnknownFormat(format.to_owned());
        if format.trim().is_empty() {
            return Self::sniff(data).ok_or_else(unknown);
        }
        let mut found = None;
        for token in format.split(|c: char| c == ';' || c.is_whitespace()) {
            if token.eq_ignore_ascii_case("compresseddepth") {
                return Err(unknown());
            }
            let this = if token.eq_ignore_ascii_case("jpeg") || token.eq_ignore_ascii_case("jpg") {
                Some(Self::Jpeg)
            } else if token.eq_ignore_ascii_case("png") {
                Some(Self::Png)
            } else {
                None
            };
            if let Some(this) = this {
                match found {
                    Some(prev) if prev != this => return Err(unknown()),
                    _ => found = Some(this),
                }
            }
        }
        found.ok_or_else(unknown)
    }

    /// Format from the magic bytes, if recognisable.
    pub fn sniff(data: &[u8]) -> Option<Self> {
        if data.starts_with(&[0xFF, 0xD8]) {
            Some(Self::Jpeg)
        } else if data.starts_with(&[0x89, b'P', b'N', b'G']) {
            Some(Self::Png)
        } else {
            None
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            Self::Jpeg => "jpeg",
            Self::Png => "png",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encodings_parse_and_reject() {
        assert_eq!(PixelEncoding::parse("rgb8").unwrap(), PixelEncoding::Rgb8);
        assert_eq!(PixelEncoding::parse("BGR8").unwrap(), PixelEncoding::Bgr8);
        assert_eq!(PixelEncoding::parse("rgba8").unwrap().bytes_per_pixel(), 4);
        assert_eq!(
            PixelEncoding::parse("bgra8").unwrap().rgb_offsets(),
            [2, 1, 0]
        );
        for bad in ["mono8", "16UC1", "yuv422", "", "rgb16"] {
            assert!(matches!(
                PixelEncoding::parse(bad),
                Err(FrameError::UnknownEncoding(_))
            ));
        }
    }

    #[test]
    fn compressed_formats_in_ros_forms() {
        let p = |s| CompressedFormat::parse(s, &[]);
        assert_eq!(p("jpeg").unwrap(), CompressedFormat::Jpeg);
        assert_eq!(p("JPG").unwrap(), CompressedFormat::Jpeg);
        assert_eq!(p("png").unwrap(), CompressedFormat::Png);
        assert_eq!(
            p("rgb8; jpeg compressed bgr8").unwrap(),
            CompressedFormat::Jpeg
        );
        assert_eq!(
            p("bgr8; png compressed bgr8").unwrap(),
            CompressedFormat::Png
        );
        assert!(p("16UC1; compressedDepth png").is_err());
        assert!(p("tiff").is_err());
        assert!(p("jpeg png").is_err());
        assert!(p("").is_err());
        assert_eq!(
            CompressedFormat::parse("", &[0xFF, 0xD8, 0xFF]).unwrap(),
            CompressedFormat::Jpeg
        );
        assert_eq!(
            CompressedFormat::parse(" ", b"\x89PNG\r\n").unwrap(),
            CompressedFormat::Png
        );
    }
}
