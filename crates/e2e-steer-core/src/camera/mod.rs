//! Camera payloads: `sensor_msgs/Image` pixel buffers and
//! `sensor_msgs/CompressedImage` JPEG / PNG, as plain slices (no ROS types).
//!
//! Everything here validates its input and returns a [`FrameError`] for a
//! wrong size, step, encoding or a corrupt payload; nothing panics.
//! [`crate::preprocess::Preprocessor`] drives these decoders into buffers it
//! owns, so the hot path allocates no Rust memory per frame.

mod error;
mod format;
pub mod jpeg;
pub mod png;
pub mod restart;
mod view;

pub use error::FrameError;
pub use format::{CompressedFormat, PixelEncoding};
pub use jpeg::{JpegDecoderKind, JpegHeader, TurboDecoder};
pub use view::PixelView;
