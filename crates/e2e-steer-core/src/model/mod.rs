//! Steering models: ONNX graphs run with tract-onnx, and the pure output
//! decoders for the paper's four formulations.
//!
//! | formulation | graph output | angle |
//! |---|---|---|
//! | `steering` | the angle (`[1,1]`, `[1]` or scalar), optional `energies` `[1,N]` | as is |
//! | `regression` | raw `[1,1]` | as is |
//! | `classification` | logits `[1,N]` | grid value at argmax |
//! | `mdn` | `weights`, `means`, `sigmas` `[1,K]` each | mean of the heaviest component |
//! | `ebm` | energies `[1,N]` | grid value at argmin |
//!
//! Angles are steering-wheel angles in radians, positive = left (REP 103).

mod axes;
mod conv_bands;
pub mod decode;
mod error;
mod facts;
mod load;
mod negligible;
mod outputs;
mod params;
mod prediction;
mod proto;
mod rewrite;
mod runtime;
mod vector_state;

pub use decode::Grid;
pub use error::ModelError;
pub use load::{onnx, onnx_model_for_path, optimise, typed_model_for_path};
pub use params::{Formulation, ModelParams, OutputRef};
pub use prediction::{Distribution, GridKind, Mode, Prediction};
pub use runtime::SteeringModel;
pub use vector_state::clear_upper_state;
