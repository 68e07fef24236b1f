//! What tract-onnx's analysis knows about the values of an ONNX graph,
//! by name: the concrete shape and, where the analysis folded it, the
//! constant value. The load-time rewrites match on these instead of on the
//! ops that computed them (an exporter may compute a shape or a constant
//! column through Shape / ConstantOfShape / Where / Tile ... nodes).

use std::collections::HashMap;

use tract_onnx::pb::ModelProto;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid;
use tract_onnx::tract_hir::internal::DimLike;
use tract_onnx::Onnx;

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
