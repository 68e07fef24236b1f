//! [`SteeringModel`]: an ONNX graph loaded once with tract-onnx, shape-fixed,
//! optimised, validated against its formulation, and decoded per frame into
//! buffers it owns.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tract_onnx::prelude::*;

use super::decode::{argmax, argmin, first_non_finite, softmax_into, Grid};
use super::load::{self, optimise};
use super::outputs::{Outputs, Selected};
use super::{Distribution, Formulation, GridKind, ModelError, ModelParams, Prediction};

/// A loaded steering model. Not `Sync`; one per inference thread.
pub struct SteeringModel {
    path: PathBuf,
    formulation: Formulation,
    grid: Grid,
    optimized: bool,
    state: TypedSimpleState,
    input: Arc<Tensor>,
    input_shape: [usize; 4],
    /// Output indices: the angle / raw head, or the three MDN outputs.
    main: usize,
    extra: Option<usize>,
    mdn: [usize; 3],
    /// Probabilities or energies over the grid, or the mixture buffers.
    values: Vec<f32>,
    means: Vec<f32>,
    sigmas: Vec<f32>,
}

impl std::fmt::Debug for SteeringModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SteeringModel")
            .field("path", &self.path)
            .field("formulation", &self.formulation)
            .field("optimized", &self.optimized)
            .finish_non_exhaustive()
    }
}

impl SteeringModel {
    /// Loads (`load.rs`), fixes the input to `[1, 3, input_height,
    /// input_width]` f32, validates input and outputs against the
    /// formulation, then optimises (falling back to the unoptimised graph if
    /// tract's optimiser fails).
    pub fn load(params: &ModelParams) -> Result<Self, ModelError> {
        let path = params.path.clone();
        let load_err = |reason: String| ModelError::Load {
            path: path.clone(),
            reason,
        };
        let input_shape = [1, 3, params.input_height, params.input_width];
        let typed = load::typed(params)?;
        let grid = params.grid();
        let Selected { main, extra, mdn } = Outputs::of(&typed, &path)?.select(params, &path)?;

        let (runnable, optimized) = optimise(typed, params.optimize, &path);
        let plan = runnable
            .into_runnable()
            .map_err(|e| load_err(format!("cannot build a plan: {e:#}")))?;
        let state = TypedSimpleState::new(&plan).map_err(|e| load_err(format!("{e:#}")))?;
        let input =
            Arc::new(Tensor::zero::<f32>(&input_shape).map_err(|e| load_err(format!("{e:#}")))?);
        let k = params.mdn_components;
        let (values, means, sigmas) = match params.formulation {
            Formulation::Classification | Formulation::Ebm => {
                (vec![0.0; grid.n], Vec::new(), Vec::new())
            }
            Formulation::Steering if extra.is_some() => (vec![0.0; grid.n], Vec::new(), Vec::new()),
            Formulation::Mdn => (vec![0.0; k], vec![0.0; k], vec![0.0; k]),
            _ => (Vec::new(), Vec::new(), Vec::new()),
        };
        Ok(Self {
            path,
            formulation: params.formulation,
            grid,
            optimized,
            state,
            input,
            input_shape,
            main,
            extra,
            mdn,
            values,
            means,
            sigmas,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
    pub fn formulation(&self) -> Formulation {
        self.formulation
    }
    /// Whether tract's optimiser ran (false after the fallback or `optimize: false`).
    pub fn is_optimized(&self) -> bool {
        self.optimized
    }
    pub fn grid(&self) -> Grid {
        self.grid
    }
    /// Number of f32 values `infer` expects.
    pub fn input_len(&self) -> usize {
        self.input_shape.iter().product()
    }

    /// Runs one `[1, 3, H, W]` tensor and decodes the angle.
    pub fn infer(&mut self, input: &[f32]) -> Result<Prediction<'_>, ModelError> {
        let expected = self.input_len();
        if input.len() != expected {
            return Err(ModelError::InputLength {
                expected,
                got: input.len(),
            });
        }
        if Arc::get_mut(&mut self.input).is_none() {
            // tract kept a reference to last frame's input: use a fresh one.
            self.input = Arc::new(
                Tensor::zero::<f32>(&self.input_shape)
                    .map_err(|e| ModelError::Run(format!("{e:#}")))?,
            );
        }
        {
            let tensor = Arc::get_mut(&mut self.input)
                .ok_or_else(|| ModelError::Run("input tensor is shared".into()))?;
            let mut view = tensor
                .try_as_plain_ram_mut()
                .map_err(|e| ModelError::Run(format!("{e:#}")))?;
            let dst = view
                .as_slice_mut::<f32>()
                .map_err(|e| ModelError::Run(format!("{e:#}")))?;
            dst.copy_from_slice(input);
        }
        let outputs = self
            .state
            .run(tvec![TValue::from_const(self.input.clone())])
            .map_err(|e| ModelError::Run(format!("{e:#}")));
        // tract's kernels leave the vector registers' upper halves dirty
        super::vector_state::clear_upper_state();
        let outputs = outputs?;
        let read = |i: usize| -> Result<&[f32], ModelError> {
            let t: &Tensor = outputs
                .get(i)
                .ok_or_else(|| ModelError::Run(format!("missing output {i}")))?;
            t.try_as_plain_ram()
                .and_then(|v| v.as_slice::<f32>())
                .map_err(|e| ModelError::Run(format!("{e:#}")))
        };
        let finite = |name: &'static str, v: &[f32]| match first_non_finite(v) {
            Some(index) => Err(ModelError::NonFinite {
                output: name,
                index,
            }),
            None => Ok(()),
        };
        let grid = self.grid;
        let angle_rad = match self.formulation {
            Formulation::Steering | Formulation::Regression => {
                let out = read(self.main)?;
                finite("angle", out)?;
                let angle = out
                    .first()
                    .copied()
                    .ok_or_else(|| ModelError::Run("empty output".into()))?;
                if let Some(e) = self.extra {
                    let energies = read(e)?;
                    finite("energies", energies)?;
                    self.values.copy_from_slice(energies);
                }
                angle
            }
            Formulation::Classification => {
                let logits = read(self.main)?;
                finite("logits", logits)?;
                softmax_into(logits, &mut self.values);
                grid.value(argmax(logits).unwrap_or(0))
            }
            Formulation::Ebm => {
                let energies = read(self.main)?;
                finite("energies", energies)?;
                self.values.copy_from_slice(energies);
                grid.value(argmin(energies).unwrap_or(0))
            }
            Formulation::Mdn => {
                let [w, m, s] = self.mdn;
                let (w, m, s) = (read(w)?, read(m)?, read(s)?);
                finite("weights", w)?;
                finite("means", m)?;
                finite("sigmas", s)?;
                self.values.copy_from_slice(w);
                self.means.copy_from_slice(m);
                self.sigmas.copy_from_slice(s);
                m[argmax(w).unwrap_or(0)]
            }
        };
        drop(outputs);
        let distribution = match self.formulation {
            Formulation::Steering if self.extra.is_some() => Distribution::Grid {
                grid,
                kind: GridKind::Energies,
                values: &self.values,
            },
            Formulation::Steering | Formulation::Regression => Distribution::None,
            Formulation::Classification => Distribution::Grid {
                grid,
                kind: GridKind::Probabilities,
                values: &self.values,
            },
            Formulation::Ebm => Distribution::Grid {
                grid,
                kind: GridKind::Energies,
                values: &self.values,
            },
            Formulation::Mdn => Distribution::Mixture {
                weights: &self.values,
                means_rad: &self.means,
                sigmas_rad: &self.sigmas,
            },
        };
        Ok(Prediction {
            angle_rad,
            distribution,
        })
    }
}
