//! Squeeze and Unsqueeze without `axes`, resolved from inferred shapes.
//!
//! Before opset 13 `axes` is an attribute. ONNX makes it optional for
//! Squeeze: without it, every dimension of size 1 goes (the reference MDN
//! export's last node is such a Squeeze). tract-onnx 0.23 requires the
//! attribute ("expected attribute 'axes'"). Here, without it:
//!
//! - **Squeeze** removes the dimensions of the inferred input shape that
//!   are 1 (tract-hir's `Squeeze` with no axes, which reads the input fact
//!   when it is wired).
//! - **Unsqueeze** requires `axes` in every opset, but the tensor it makes
//!   depends only on its output shape: the axes are where that shape, as
//!   inferred (from `value_info`, a declared graph output or the consumers),
//!   has the 1s the input lacks. Without an inferred output shape the error
//!   names the node.
//!
//! With `axes`, and from opset 13 on, tract-onnx's own builders run.

use std::sync::OnceLock;

use tract_onnx::model::ParsingContext;
use tract_onnx::pb::NodeProto;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::*;
use tract_onnx::tract_hir::internal::*;
use tract_onnx::tract_hir::ops::array::{AddDims, Squeeze};
use tract_onnx::Onnx;

type Builder = fn(&ParsingContext, &NodeProto) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)>;

static STOCK: OnceLock<(Builder, Builder)> = OnceLock::new();

/// Registers the two builders on `onnx` (keeping tract-onnx's own for the
/// forms they handle).
pub fn register(onnx: &mut Onnx) {
    let stock = |name: &str| onnx.op_register.0.get(name).copied();
    if let (Some(squeeze), Some(unsqueeze)) = (stock("Squeeze"), stock("Unsqueeze")) {
        STOCK.get_or_init(|| (squeeze, unsqueeze));
        onnx.op_register.insert("Squeeze", squeeze_builder);
        onnx.op_register.insert("Unsqueeze", unsqueeze_builder);
    }
}

fn without_axes(ctx: &ParsingContext, node: &NodeProto) -> bool {
    ctx.onnx_operator_set_version < 13 && !node.attribute.iter().any(|a| a.name == "axes")
}

fn stock() -> TractResult<&'static (Builder, Builder)> {
    STOCK
        .get()
        .ok_or_else(|| format_err!("tract-onnx's Squeeze / Unsqueeze builders are missing"))
}

fn squeeze_builder(
    ctx: &ParsingContext,
    node: &NodeProto,
) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    if without_axes(ctx, node) {
        return Ok((expand(Squeeze::new(None)), vec![]));
    }
    (stock()?.0)(ctx, node)
}

fn unsqueeze_builder(
    ctx: &ParsingContext,
    node: &NodeProto,
) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    if without_axes(ctx, node) {
        return Ok((expand(UnsqueezeToInferred), vec![]));
    }
    (stock()?.1)(ctx, node)
}

/// The axes at which `input` gets a 1 to become `output`, if it can.
/// Greedy: an output dimension equal to the input's next one is that one,
/// any other must be a new 1. Any fit gives the same tensor (the data does
/// not move), and greedy finds one whenever one exists.
pub fn inserted_axes(input: &[TDim], output: &[TDim]) -> Option<Vec<isize>> {
    let mut axes = Vec::new();
    let mut next = input.iter().peekable();
    for (o, dim) in output.iter().enumerate() {
        if next.peek() == Some(&dim) {
            next.next();
        } else if dim.is_one() {
            axes.push(o as isize);
        } else {
            return None;
        }
    }
    next.peek().is_none().then_some(axes)
}

/// Unsqueeze without `axes`: its output shape, once inferred, says where.
#[derive(Debug, Clone, Hash, PartialEq, Eq)]
struct UnsqueezeToInferred;

impl Expansion for UnsqueezeToInferred {
    fn name(&self) -> StaticName {
        "UnsqueezeToInferred".into()
    }

    fn rules<'r, 'p: 'r, 's: 'r>(
        &'s self,
        s: &mut Solver<'r>,
        inputs: &'p [TensorProxy],
        outputs: &'p [TensorProxy],
    ) -> InferenceResult {
        check_input_arity(inputs, 1)?;
        check_output_arity(outputs, 1)?;
        s.equals(&outputs[0].datum_type, &inputs[0].datum_type)?;
        s.given_2(
            &inputs[0].shape,
            &outputs[0].shape,
            move |_, input, output| {
                if inserted_axes(&input, &output).is_none() {
                    bail!("Unsqueeze: {output:?} is not {input:?} with axes of size 1 inserted");
                }
                Ok(())
            },
        )
    }

    fn wire(
        &self,
        prefix: &str,
        _model: &mut TypedModel,
        _inputs: &[OutletId],
    ) -> TractResult<TVec<OutletId>> {
        bail!("{prefix}: Unsqueeze without `axes` needs its inferred output shape")
    }

    fn wire_with_inference_model_and_node(
        &self,
        prefix: &str,
        _model: &InferenceModel,
        node: &InferenceNode,
        typed: &mut TypedModel,
        inputs: &[OutletId],
    ) -> TractResult<TVec<OutletId>> {
        let input = typed.outlet_fact(inputs[0])?.shape.to_tvec();
        let output = node.outputs[0].fact.shape.concretize().ok_or_else(|| {
            format_err!(
                "{prefix}: Unsqueeze without `axes` (required before opset 13) and its output \
                 shape could not be inferred; declare it in value_info or add `axes`"
            )
        })?;
        let axes = inserted_axes(&input, &output).ok_or_else(|| {
            format_err!("{prefix}: Unsqueeze output {output:?} is not {input:?} with 1s inserted")
        })?;
        AddDims::new(axes).wire(prefix, typed, inputs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::load::onnx;
    use tract_onnx::pb;

    fn models(name: &str) -> std::path::PathBuf {
        crate::repo_root().join("models/contract").join(name)
    }

    /// The reference MDN's last node: tract-onnx alone refuses it, the
    /// node's parser squeezes the inferred [1, 1, 1] to a scalar.
    #[test]
    fn a_squeeze_without_axes_removes_the_inferred_ones() {
        let path = models("refform_mdn.onnx");
        let stock = tract_onnx::onnx().model_for_path(&path);
        let Err(e) = stock else {
            panic!("tract-onnx alone parses a Squeeze without axes: the workaround can go");
        };
        let e = format!("{e:#}");
        assert!(e.contains("axes"), "{e}");
        let typed = onnx()
            .model_for_path(&path)
            .unwrap()
            .with_input_fact(0, f32::fact([1, 3, 68, 264]).into())
            .unwrap()
            .into_typed()
            .unwrap();
        assert_eq!(
            typed.output_fact(0).unwrap().shape.as_concrete(),
            Some(&[][..])
        );
    }

    fn value(name: &str, shape: Option<&[i64]>) -> pb::ValueInfoProto {
        use pb::tensor_shape_proto::{dimension::Value, Dimension};
        let shape = shape.map(|s| pb::TensorShapeProto {
            dim: s
                .iter()
                .map(|&d| Dimension {
                    value: Some(Value::DimValue(d)),
                    ..Dimension::default()
                })
                .collect(),
        });
        pb::ValueInfoProto {
            name: name.into(),
            r#type: Some(pb::TypeProto {
                value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                    elem_type: pb::tensor_proto::DataType::Float as i32,
                    shape,
                })),
                ..pb::TypeProto::default()
            }),
            ..pb::ValueInfoProto::default()
        }
    }

    /// `x [2, 3] -> Unsqueeze (no axes) -> y`, `y` declared `declared`.
    fn unsqueeze_model(declared: Option<&[i64]>) -> pb::ModelProto {
        let node = pb::NodeProto {
            name: "Unsqueeze_0".into(),
            op_type: "Unsqueeze".into(),
            input: vec!["x".into()],
            output: vec!["y".into()],
            ..pb::NodeProto::default()
        };
        let graph = pb::GraphProto {
            node: vec![node],
            input: vec![value("x", Some(&[2, 3]))],
            output: vec![value("y", None)],
            value_info: declared.map(|d| value("y", Some(d))).into_iter().collect(),
            ..pb::GraphProto::default()
        };
        pb::ModelProto {
            ir_version: 4,
            opset_import: vec![pb::OperatorSetIdProto {
                domain: String::new(),
                version: 9,
            }],
            graph: Some(graph),
            ..pb::ModelProto::default()
        }
    }

    #[test]
    fn an_unsqueeze_without_axes_follows_its_inferred_output_shape() {
        let typed = onnx()
            .model_for_proto_model(&unsqueeze_model(Some(&[2, 1, 3, 1])))
            .unwrap()
            .into_typed()
            .unwrap();
        assert_eq!(
            typed.output_fact(0).unwrap().shape.as_concrete(),
            Some(&[2, 1, 3, 1][..])
        );
        let x = Tensor::from_shape(&[2, 3], &[1f32, 2., 3., 4., 5., 6.]).unwrap();
        let y = typed
            .into_runnable()
            .unwrap()
            .run(tvec![x.into_tvalue()])
            .unwrap();
        assert_eq!(y[0].shape(), &[2, 1, 3, 1]);
        // Without a declared (or otherwise inferred) output shape: an error
        // that names the node.
        let e = onnx()
            .model_for_proto_model(&unsqueeze_model(None))
            .and_then(|m| m.into_typed())
            .unwrap_err();
        assert!(format!("{e:#}").contains("Unsqueeze_0"), "{e:#}");
        // A declared shape that is not the input with ones inserted.
        let e = onnx()
            .model_for_proto_model(&unsqueeze_model(Some(&[3, 1, 2])))
            .and_then(|m| m.into_typed())
            .unwrap_err();
        assert!(format!("{e:#}").contains("Unsqueeze"), "{e:#}");
    }

    fn dims(v: &[i64]) -> Vec<TDim> {
        v.iter().map(|&d| TDim::from(d)).collect()
    }

    #[test]
    fn inserted_axes_are_where_the_new_ones_are() {
        let f = |i: &[i64], o: &[i64]| inserted_axes(&dims(i), &dims(o));
        assert_eq!(f(&[1664], &[1, 1664]), Some(vec![0]));
        assert_eq!(f(&[1, 1664], &[1, 1, 1664]), Some(vec![1]));
        assert_eq!(f(&[5, 3], &[5, 1, 3, 1]), Some(vec![1, 3]));
        assert_eq!(f(&[], &[1, 1]), Some(vec![0, 1]));
        assert_eq!(f(&[2, 3], &[2, 3]), Some(vec![]));
        assert_eq!(f(&[2, 3], &[3, 2]), None);
        assert_eq!(f(&[2, 3], &[2]), None);
        assert_eq!(f(&[2, 3], &[2, 4, 3]), None);
    }
}
