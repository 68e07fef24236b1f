//! The graph's outputs and which of them a formulation decodes: chosen by
//! name or by position (`OutputRef`), checked against the expected shapes.
//! A miss names every output the graph has.

use std::path::Path;

use tract_onnx::prelude::*;

use super::params::OutputRef;
use super::{Formulation, ModelError, ModelParams};

/// Names and concrete shapes of a typed model's outputs.
pub(super) struct Outputs {
    names: Vec<String>,
    shapes: Vec<Option<Vec<usize>>>,
}

/// The indices a formulation reads: the angle / raw head, the optional
/// energies, the three MDN outputs.
pub(super) struct Selected {
    pub main: usize,
    pub extra: Option<usize>,
    pub mdn: [usize; 3],
}

fn shape_str(shape: Option<&[usize]>) -> String {
    match shape {
        Some(s) => format!("{s:?}"),
        None => "a symbolic shape".into(),
    }
}

impl Outputs {
    pub fn of(model: &TypedModel, path: &Path) -> Result<Self, ModelError> {
        let load_err = |e: TractError| ModelError::Load {
            path: path.to_owned(),
            reason: format!("{e:#}"),
        };
        let outlets = model.output_outlets().map_err(load_err)?;
        let mut names = Vec::new();
        let mut shapes = Vec::new();
        for (i, &o) in outlets.iter().enumerate() {
            let name = model
                .outlet_label(o)
                .map(str::to_owned)
                .unwrap_or_else(|| model.node(o.node).name.clone());
            let fact = model.output_fact(i).map_err(load_err)?;
            if fact.datum_type != f32::datum_type() {
                return Err(ModelError::Output {
                    path: path.to_owned(),
                    expected: format!("f32 output `{name}`"),
                    found: format!("{:?}", fact.datum_type),
                });
            }
            shapes.push(fact.shape.as_concrete().map(|s| s.to_vec()));
            names.push(name);
        }
        Ok(Self { names, shapes })
    }

    /// Every output: position, name, shape.
    fn describe(&self) -> String {
        let parts: Vec<String> = self
            .names
            .iter()
            .zip(&self.shapes)
            .enumerate()
            .map(|(i, (n, s))| format!("{i}: `{n}` {}", shape_str(s.as_deref())))
            .collect();
        if parts.is_empty() {
            "no outputs".into()
        } else {
            format!("outputs {}", parts.join(", "))
        }
    }

    /// The index `r` refers to, if the graph has it.
    fn find(&self, r: &OutputRef) -> Option<usize> {
        match r {
            OutputRef::Position(i) => (*i < self.names.len()).then_some(*i),
            OutputRef::Name(n) if n.is_empty() => (!self.names.is_empty()).then_some(0),
            OutputRef::Name(n) => self.names.iter().position(|m| m == n),
        }
    }

    fn numel(&self, i: usize) -> Option<usize> {
        self.shapes[i].as_ref().map(|s| s.iter().product())
    }

    /// What was asked for, for an error: with a hint when a position was
    /// given that is also the name of an output.
    fn wanted(&self, r: &OutputRef) -> String {
        match r {
            OutputRef::Position(i) if self.names.iter().any(|n| *n == i.to_string()) => format!(
                "an output at position {i} (an unquoted number is a position; to choose the \
                 output named `{i}`, quote it: '{i}')"
            ),
            OutputRef::Position(i) => format!("an output at position {i}"),
            OutputRef::Name(n) if n.is_empty() => "at least one output".into(),
            OutputRef::Name(n) => format!("an output named `{n}`"),
        }
    }

    /// Picks the output indices for the formulation and checks their shapes.
    pub fn select(&self, p: &ModelParams, path: &Path) -> Result<Selected, ModelError> {
        let mismatch = |expected: String| ModelError::Output {
            path: path.to_owned(),
            expected,
            found: self.describe(),
        };
        let pick = |r: &OutputRef| self.find(r).ok_or_else(|| mismatch(self.wanted(r)));
        let row = |i: usize, n: usize| {
            let s = self.shapes[i].as_deref();
            s == Some(&[1, n][..]) || (s == Some(&[n][..]))
        };
        let f = p.formulation.name();
        match p.formulation {
            Formulation::Steering | Formulation::Regression => {
                let i = pick(&p.output)?;
                let ok = match p.formulation {
                    Formulation::Regression => self.shapes[i].as_deref() == Some(&[1, 1][..]),
                    _ => {
                        self.numel(i) == Some(1)
                            && self.shapes[i].as_ref().is_some_and(|s| s.len() <= 2)
                    }
                };
                if !ok {
                    let want = if p.formulation == Formulation::Regression {
                        "[1, 1]"
                    } else {
                        "[1, 1], [1] or a scalar"
                    };
                    return Err(mismatch(format!(
                        "{f}: output `{}` of shape {want}",
                        self.names[i]
                    )));
                }
                let extra =
                    if p.formulation == Formulation::Steering && !p.energies_output.is_unset() {
                        match self.find(&p.energies_output) {
                            Some(e) if e != i && row(e, p.grid_n) => Some(e),
                            Some(e) if e != i => {
                                return Err(mismatch(format!(
                                    "{f}: energies output `{}` of shape [1, {}] (grid_n)",
                                    self.names[e], p.grid_n
                                )))
                            }
                            _ => None,
                        }
                    } else {
                        None
                    };
                Ok(Selected {
                    main: i,
                    extra,
                    mdn: [0; 3],
                })
            }
            Formulation::Classification | Formulation::Ebm => {
                let i = pick(&p.output)?;
                if self.shapes[i].as_deref() != Some(&[1, p.grid_n][..]) {
                    return Err(mismatch(format!(
                        "{f}: output `{}` of shape [1, {}] (grid_n)",
                        self.names[i], p.grid_n
                    )));
                }
                Ok(Selected {
                    main: i,
                    extra: None,
                    mdn: [0; 3],
                })
            }
            Formulation::Mdn => {
                let k = p.mdn_components;
                let mut idx = [0; 3];
                for (slot, r) in idx.iter_mut().zip([
                    &p.mdn_weights_output,
                    &p.mdn_means_output,
                    &p.mdn_sigmas_output,
                ]) {
                    let i = pick(r)?;
                    if self.shapes[i].as_deref() != Some(&[1, k][..]) {
                        return Err(mismatch(format!(
                            "{f}: output `{}` of shape [1, {k}] (mdn_components)",
                            self.names[i]
                        )));
                    }
                    *slot = i;
                }
                Ok(Selected {
                    main: idx[0],
                    extra: None,
                    mdn: idx,
                })
            }
        }
    }
}
