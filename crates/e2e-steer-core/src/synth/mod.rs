//! Synthetic camera frames: a procedural road renderer (pure, no I/O) and
//! the demo drive it renders. The hardware-in-the-loop harness reuses the
//! renderer; `e2e-steer synth demo` writes a recording from the drive.
//!
//! - [`camera`]: the pinhole camera (Sekonix SF3324 like: 1920x1208, 120 deg HFOV, 1.5 m high).
//! - [`road`]: the lane centre ahead in the car frame from offset, heading error, curvature.
//! - [`render`]: the renderer ([`Renderer::render`] one frame into an RGB8 buffer).
//! - [`drive`]: the demo drive (road curvature profile, speed, poses, the
//!   human's steering-wheel angle, the PACMod reports a recording would hold).

pub mod camera;
pub mod drive;
pub mod noise;
pub mod render;
pub mod road;
pub mod training;

pub use camera::CameraModel;
pub use render::{Renderer, RoadLook, RoadView, SideRoadView, Style, Window, WINDOW_FILL};
pub use road::{CentreLine, RoadScene};

#[cfg(test)]
mod tests;
