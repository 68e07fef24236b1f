//! What tract-onnx's analysis knows about the values of an ONNX graph,
//! by name: the concrete shape and, where the analysis folded it, the
//! constant value. The load-time rewrites match on these instead of on the
//! ops that computed them (an exporter may compute a shape or a constant
//! column through Shape / ConstantOfShape / Where / Tile ... nodes). Also
//! the one matcher both rewrites share: a BatchNormalization as an affine
//! map.

use std::collections::HashMap;

use tract_onnx::pb::{GraphProto, ModelProto};
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid;
use tract_onnx::tract_hir::internal::DimLike;
use tract_onnx::Onnx;

use super::proto::{attr_f, attr_i, uses};

#[derive(Debug, Default)]
pub struct Facts {
    shapes: HashMap<String, Vec<usize>>,
    values: HashMap<String, Arc<Tensor>>,
}

impl Facts {
    /// Parses `proto` with `onnx` and runs tract's analysis with the single
    /// graph input fixed to f32 `input_shape` (the analysis goes on past a
    /// node it cannot infer; the values after it stay unknown).
    pub fn of(
        onnx: &Onnx,
        proto: &ModelProto,
        dir: Option<&str>,
        input_shape: &[usize],
    ) -> TractResult<Self> {
        let parsed = onnx.parse(proto, dir)?;
        let mut model = parsed.model;
        if model.input_outlets()?.len() == 1 {
            model.set_input_fact(0, f32::fact(input_shape).into())?;
        }
        // Errors leave the facts they concern unknown, which is all a
        // rewrite needs: it only acts on what is known.
        let _ = model.analyse(true);
        let mut facts = Self::default();
        for (name, outlet) in parsed.outlets_by_name {
            let fact = model.outlet_fact(outlet)?;
            if let Some(shape) = fact.shape.concretize() {
                if let Some(shape) = shape.iter().map(|d| d.to_usize().ok()).collect() {
                    facts.shapes.insert(name.clone(), shape);
                }
            }
            if let Some(value) = fact.value.concretize() {
                facts.values.insert(name, value);
            }
        }
        Ok(facts)
    }

    /// The concrete shape of the value `name`.
    pub fn shape(&self, name: &str) -> Option<&[usize]> {
        self.shapes.get(name).map(Vec::as_slice)
    }

    /// The constant value of `name`, if the analysis folded it.
    pub fn value(&self, name: &str) -> Option<&Tensor> {
        self.values.get(name).map(|t| &**t)
    }

    /// The constant f32 values of `name` in C order.
    pub fn f32s(&self, name: &str) -> Option<Vec<f32>> {
        let t = self.value(name)?;
        if t.datum_type() != f32::datum_type() {
            return None;
        }
        let view = t.to_plain_array_view::<f32>().ok()?;
        Some(view.iter().copied().collect())
    }

    pub fn is_const(&self, name: &str) -> bool {
        self.values.contains_key(name)
    }
}

/// A BatchNormalization (inference form) that is the only reader of `x`
/// (`[n, h, ...]`, normalised over axis 1), as the per-channel affine map
/// `s * x + t`: its index, `s` and `t`.
pub fn batch_norm_after(
    g: &GraphProto,
    facts: &Facts,
    x: &str,
    h: usize,
) -> Option<(usize, Vec<f64>, Vec<f64>)> {
    if uses(g, x) != 1 {
        return None;
    }
    let i = g
        .node
        .iter()
        .position(|n| n.input.first().is_some_and(|i| i == x))?;
    let n = &g.node[i];
    let plain = n.op_type == "BatchNormalization"
        && n.domain.is_empty()
        && n.input.len() == 5
        && attr_i(n, "training_mode", 0) == 0
        && n.output
            .iter()
            .skip(1)
            .all(|o| o.is_empty() || uses(g, o) == 0);
    if !plain {
        return None;
    }
    let param = |k: usize| {
        let v = facts.f32s(&n.input[k])?;
        (v.len() == h).then_some(v)
    };
    let (scale, shift, mean, var) = (param(1)?, param(2)?, param(3)?, param(4)?);
    let eps = attr_f(n, "epsilon", 1e-5) as f64;
    let s: Vec<f64> = (0..h)
        .map(|j| scale[j] as f64 / (var[j] as f64 + eps).sqrt())
        .collect();
    let t: Vec<f64> = (0..h)
        .map(|j| shift[j] as f64 - mean[j] as f64 * s[j])
        .collect();
    Some((i, s, t))
}
