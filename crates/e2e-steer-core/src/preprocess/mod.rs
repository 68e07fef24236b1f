//! Camera frame -> model input, exactly as the reference stack did it:
//! RGB, crop (default rows 520..864, columns 300..1620 of 1920x1208),
//! bilinear resize to 264x68 with OpenCV `INTER_LINEAR` semantics (bit-exact
//! with its fixed-point arithmetic), float32 / 255, NCHW `[1, 3, 68, 264]`.

pub mod banded;
mod params;
mod pipeline;
pub mod resize;

pub use banded::{BandJob, BandWorker, InlineWorker};
pub use params::PreprocessParams;
pub use pipeline::{PreprocessInitError, Preprocessor};
pub use resize::LinearResize;
