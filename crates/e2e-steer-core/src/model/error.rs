//! Typed model errors: they name the file and what was expected vs found.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{path}: cannot load ONNX model: {reason}")]
    Load { path: PathBuf, reason: String },
    #[error("{path}: input: expected {expected}, found {found}")]
    Input {
        path: PathBuf,
        expected: String,
        found: String,
    },
    #[error("{path}: output: expected {expected}, found {found}")]
    Output {
        path: PathBuf,
        expected: String,
        found: String,
    },
    #[error("input tensor has {got} values, expected {expected}")]
    InputLength { expected: usize, got: usize },
    #[error("inference failed: {0}")]
    Run(String),
    #[error("model output `{output}` has a non-finite value at index {index}")]
    NonFinite { output: &'static str, index: usize },
}
