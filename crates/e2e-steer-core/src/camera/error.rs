//! Typed errors for camera payloads.

/// Why a camera frame was rejected. Every variant says what was expected and
/// what arrived.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("unsupported image encoding {0:?} (expected rgb8, bgr8, rgba8 or bgra8)")]
    UnknownEncoding(String),
    #[error("unsupported compressed image format {0:?} (expected jpeg or png)")]
    UnknownFormat(String),
    #[error("frame is {got_width}x{got_height}, expected {want_width}x{want_height}")]
    WrongSize {
        got_width: usize,
        got_height: usize,
        want_width: usize,
        want_height: usize,
    },
    #[error(
        "row step {step} bytes is smaller than width {width} x {bytes_per_pixel} bytes per pixel"
    )]
    BadStep {
        step: usize,
        width: usize,
        bytes_per_pixel: usize,
    },
    #[error("image data is {got} bytes, expected {want} (step {step} x height {height})")]
    DataLength {
        got: usize,
        want: usize,
        step: usize,
        height: usize,
    },
    #[error("corrupt {format} payload: {reason}")]
    Corrupt {
        format: &'static str,
        reason: String,
    },
    #[error("unsupported {format} image: {what}")]
    Unsupported { format: &'static str, what: String },
    #[error("decode buffer of {have} bytes is too small for {need} bytes")]
    BufferTooSmall { have: usize, need: usize },
}
