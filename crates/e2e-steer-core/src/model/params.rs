//! Model parameters (a section of the node's parameters file).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::Grid;
use crate::param::ParamError;

/// How the graph's output becomes an angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// The graph outputs the angle (decoding inside the graph).
    #[default]
    Steering,
    /// A raw `[1,1]` regression head.
    Regression,
    /// Raw logits over the grid; angle at the argmax.
    Classification,
    /// Raw mixture weights, means, sigmas; mean of the heaviest component.
    Mdn,
    /// Raw energies over the grid; angle at the argmin.
    Ebm,
}

impl Formulation {
    pub const fn name(self) -> &'static str {
        match self {
            Self::Steering => "steering",
            Self::Regression => "regression",
            Self::Classification => "classification",
            Self::Mdn => "mdn",
            Self::Ebm => "ebm",
        }
    }
}

/// A graph output, by name or by position (0 = the first). In the
/// parameters file a string is a name and an integer a position: the
/// reference exports name their outputs by numbers (`"156"`), which must be
/// quoted to be read as names.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(untagged)]
pub enum OutputRef {
    Position(usize),
    /// A name; the empty name means the first output.
    Name(String),
}

impl OutputRef {
    pub fn name(name: &str) -> Self {
        Self::Name(name.into())
    }

    /// Unset: the empty name.
    pub fn is_unset(&self) -> bool {
        matches!(self, Self::Name(n) if n.is_empty())
    }
}

impl Default for OutputRef {
    fn default() -> Self {
        Self::Name(String::new())
    }
}

impl std::fmt::Display for OutputRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Position(i) => write!(f, "position {i}"),
            Self::Name(n) if n.is_empty() => write!(f, "the first output"),
            Self::Name(n) => write!(f, "`{n}`"),
        }
    }
}

impl<'de> Deserialize<'de> for OutputRef {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = OutputRef;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("an output name (a string) or position (an integer from 0)")
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<OutputRef, E> {
                usize::try_from(v)
                    .map(OutputRef::Position)
                    .map_err(|_| E::custom(format!("output position {v} is too large")))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<OutputRef, E> {
                u64::try_from(v)
                    .map_err(|_| E::custom(format!("output position {v} is negative")))
                    .and_then(|v| self.visit_u64(v))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<OutputRef, E> {
                Ok(OutputRef::Name(v.into()))
            }
        }
        d.deserialize_any(V)
    }
}

/// Which file, which formulation and the contract to validate it against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelParams {
    /// ONNX file; relative paths resolve against the parameters file's folder.
    pub path: PathBuf,
    pub formulation: Formulation,
    /// Name of the single graph input.
    pub input_name: String,
    pub input_width: usize,
    pub input_height: usize,
    /// The output to decode, by name or position; unset = the first output.
    pub output: OutputRef,
    /// `steering` only: an optional extra output with energies `[1, grid_n]`,
    /// exposed for diagnostics when the graph has it.
    pub energies_output: OutputRef,
    /// Classification bin centres / EBM candidates: `linspace(grid_min, grid_max, grid_n)` rad.
    pub grid_min: f64,
    pub grid_max: f64,
    pub grid_n: usize,
    /// MDN: number of Gaussians and the three outputs.
    pub mdn_components: usize,
    pub mdn_weights_output: OutputRef,
    pub mdn_means_output: OutputRef,
    pub mdn_sigmas_output: OutputRef,
    /// Split an EBM concat head (`rewrite.rs`) and run tract's optimiser
    /// (`model::optimise`: without its ConcatThenEinsum pass if the full one
    /// fails, the unoptimised graph if that fails too). `false`: the graph
    /// as in the file, unoptimised.
    pub optimize: bool,
}

impl Default for ModelParams {
    fn default() -> Self {
        Self {
            path: PathBuf::new(),
            formulation: Formulation::default(),
            input_name: "x".into(),
            input_width: 264,
            input_height: 68,
            output: OutputRef::default(),
            energies_output: OutputRef::name("energies"),
            grid_min: -4.5,
            grid_max: 4.5,
            grid_n: 512,
            mdn_components: 5,
            mdn_weights_output: OutputRef::name("weights"),
            mdn_means_output: OutputRef::name("means"),
            mdn_sigmas_output: OutputRef::name("sigmas"),
            optimize: true,
        }
    }
}

impl ModelParams {
    pub fn grid(&self) -> Grid {
        Grid {
            min: self.grid_min,
            max: self.grid_max,
            n: self.grid_n,
        }
    }

    /// Checks the values; the error names the offending key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |key: &str, reason: String| Err(ParamError::new(key, reason));
        if self.path.as_os_str().is_empty() {
            return bad("path", "is empty: set the ONNX model file".into());
        }
        if self.input_name.is_empty() {
            return bad("input_name", "is empty".into());
        }
        if self.input_width == 0 || self.input_height == 0 {
            return bad(
                "input_width",
                format!("{}x{} is not a size", self.input_width, self.input_height),
            );
        }
        if !(self.grid_min.is_finite() && self.grid_max.is_finite())
            || self.grid_min >= self.grid_max
        {
            return bad(
                "grid_min",
                format!(
                    "grid {}..{} must be finite and increasing",
                    self.grid_min, self.grid_max
                ),
            );
        }
        if self.grid_n < 2 || self.grid_n > 100_000 {
            return bad("grid_n", format!("{} is not in 2..=100000", self.grid_n));
        }
        if self.formulation == Formulation::Mdn {
            if self.mdn_components == 0 || self.mdn_components > 1000 {
                return bad(
                    "mdn_components",
                    format!("{} is not in 1..=1000", self.mdn_components),
                );
            }
            for (key, v) in [
                ("mdn_weights_output", &self.mdn_weights_output),
                ("mdn_means_output", &self.mdn_means_output),
                ("mdn_sigmas_output", &self.mdn_sigmas_output),
            ] {
                if v.is_unset() {
                    return bad(key, "is empty".into());
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_keys() {
        let ok = ModelParams {
            path: "m.onnx".into(),
            ..ModelParams::default()
        };
        ok.validate().unwrap();
        assert_eq!(ModelParams::default().validate().unwrap_err().key, "path");
        let g = ModelParams {
            grid_min: 1.0,
            grid_max: -1.0,
            ..ok.clone()
        };
        assert_eq!(g.validate().unwrap_err().key, "grid_min");
        let n = ModelParams {
            grid_n: 1,
            ..ok.clone()
        };
        assert_eq!(n.validate().unwrap_err().key, "grid_n");
        let m = ModelParams {
            formulation: Formulation::Mdn,
            mdn_components: 0,
            ..ok
        };
        assert_eq!(m.validate().unwrap_err().key, "mdn_components");
    }

    #[test]
    fn outputs_are_names_or_positions() {
        #[derive(Deserialize)]
        struct T {
            o: OutputRef,
        }
        let o = |yaml: &str| serde_yaml_ng::from_str::<T>(yaml).map(|t| t.o);
        assert_eq!(o("o: 1").unwrap(), OutputRef::Position(1));
        assert_eq!(o("o: '156'").unwrap(), OutputRef::name("156"));
        assert_eq!(
            o("o: onnx::ArgMin_132").unwrap(),
            OutputRef::name("onnx::ArgMin_132")
        );
        assert_eq!(o("o: ''").unwrap(), OutputRef::default());
        let e = o("o: -1").unwrap_err().to_string();
        assert!(e.contains("negative"), "{e}");
        assert!(o("o: 1.5").is_err());
        // Written back as read.
        let y = serde_yaml_ng::to_string(&OutputRef::Position(0)).unwrap();
        assert_eq!(y.trim(), "0");
        let y = serde_yaml_ng::to_string(&OutputRef::name("156")).unwrap();
        assert_eq!(y.trim(), "'156'");
    }
}
