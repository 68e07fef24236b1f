//! Negligible float32 weights flushed to zero before tract loads a model:
//! denormal ones, and those below 2^-64 of their tensor's largest.
//!
//! Training leaves dead units whose weights decay towards zero, through
//! every magnitude down to f32's denormals (below 1.18e-38): in the
//! reference EBM exports, 72 % of the first head layer's weights
//! (ebm-512-s1) are denormal, and a conv layer of ebm-spatial-0-s2 holds
//! weights at every decade from 1e-5 to 1e-45. On x86 a multiply whose
//! operand or product is denormal takes a microcode assist, about a hundred
//! cycles, unless the thread runs with flush-to-zero, which Rust code
//! cannot switch on soundly. Tiny weights times small activations make
//! such products even where no weight is denormal: tract ran
//! ebm-spatial-0-s2's conv3 at 750 us against 158 us for the same layer of
//! a model without them, and onnxruntime took 140-380 ms per frame on
//! these files (`docs/performance.md`).
//!
//! A weight below 2^-64 of the largest in its tensor adds a term 2^-40
//! below float32's resolution (2^-24) of what a weight of ordinary size adds
//! for the same input. On the six reference exports the flushed models'
//! outputs are bit-identical to the originals' under onnxruntime, and
//! `tests/parity_models.rs` checks every output against onnxruntime on the
//! original files.

use tract_onnx::pb::{self, GraphProto, TensorProto};

const FLOAT: i32 = pb::tensor_proto::DataType::Float as i32;

/// The magnitude, relative to a tensor's largest, below which a value is
/// negligible.
const RELATIVE: f32 = 1.0 / 18_446_744_073_709_551_616.0; // 2^-64

/// Flushes the negligible values of every float32 initializer and Constant
/// node of `graph` to zero (of the same sign); returns how many.
pub fn flush_negligible(graph: &mut GraphProto) -> usize {
    let mut n = 0;
    for t in &mut graph.initializer {
        n += flush(t);
    }
    for node in &mut graph.node {
        if node.op_type == "Constant" && node.domain.is_empty() {
            for a in &mut node.attribute {
                if let Some(t) = a.t.as_mut() {
                    n += flush(t);
                }
            }
        }
    }
    n
}

fn flush(t: &mut TensorProto) -> usize {
    if t.data_type != FLOAT {
        return 0;
    }
    let raw = |c: &[u8]| f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    let largest = t
        .float_data
        .iter()
        .copied()
        .chain(t.raw_data.chunks_exact(4).map(raw))
        .fold(0f32, |m, v| m.max(v.abs()));
    let floor = (largest * RELATIVE).max(f32::MIN_POSITIVE);
    let negligible = |v: f32| v != 0.0 && v.abs() < floor;
    let mut n = 0;
    for v in &mut t.float_data {
        if negligible(*v) {
            *v = 0f32.copysign(*v);
            n += 1;
        }
    }
    for chunk in t.raw_data.chunks_exact_mut(4) {
        let v = raw(chunk);
        if negligible(v) {
            chunk.copy_from_slice(&0f32.copysign(v).to_le_bytes());
            n += 1;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::proto::f32_tensor;

    #[test]
    fn only_negligible_values_go() {
        // Largest 1.0: the floor is 2^-64 = 5.4e-20.
        let values = [1.0, -1e-39, 1e-45, -3e-20, 6e-20, 0.0, 1e-30];
        let want = [1.0, -0.0, 0.0, -0.0, 6e-20, 0.0, 0.0];
        // Largest 1e-30: the floor is f32's smallest normal.
        let small = [1e-30, 2e-38, 1e-39];
        let small_want = [1e-30, 2e-38, 0.0];
        let mut g = GraphProto {
            initializer: vec![
                f32_tensor("raw".into(), &[values.len()], &values),
                TensorProto {
                    name: "floats".into(),
                    dims: vec![values.len() as i64],
                    data_type: FLOAT,
                    float_data: values.to_vec(),
                    ..TensorProto::default()
                },
                f32_tensor("small".into(), &[3], &small),
            ],
            node: vec![pb::NodeProto {
                op_type: "Constant".into(),
                output: vec!["c".into()],
                attribute: vec![pb::AttributeProto {
                    name: "value".into(),
                    t: Some(f32_tensor(String::new(), &[2], &[3e-40, 2.0])),
                    ..pb::AttributeProto::default()
                }],
                ..pb::NodeProto::default()
            }],
            ..GraphProto::default()
        };
        assert_eq!(flush_negligible(&mut g), 4 + 4 + 1 + 1);
        let floats = |t: &TensorProto| -> Vec<u32> {
            t.raw_data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]).to_bits())
                .chain(t.float_data.iter().map(|v| v.to_bits()))
                .collect()
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(floats(&g.initializer[0]), bits(&want));
        assert_eq!(floats(&g.initializer[1]), bits(&want));
        assert_eq!(floats(&g.initializer[2]), bits(&small_want));
        let c = g.node[0].attribute[0].t.as_ref().unwrap();
        assert_eq!(floats(c), bits(&[0.0, 2.0]));
        assert_eq!(flush_negligible(&mut g), 0, "nothing left");
    }
}
