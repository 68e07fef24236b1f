//! Small helpers over the ONNX protobuf (tract-onnx's `pb`) for the
//! load-time rewrites: attributes, who produces and who uses a value, new
//! tensors, and dropping what a rewrite left unused.

use std::collections::HashSet;

use tract_onnx::pb::{self, GraphProto, NodeProto, TensorProto};

const FLOAT: i32 = pb::tensor_proto::DataType::Float as i32;
const INT64: i32 = pb::tensor_proto::DataType::Int64 as i32;

pub fn attr_i(n: &NodeProto, name: &str, default: i64) -> i64 {
    n.attribute
        .iter()
        .find(|a| a.name == name)
        .map_or(default, |a| a.i)
}

pub fn attr_f(n: &NodeProto, name: &str, default: f32) -> f32 {
    n.attribute
        .iter()
        .find(|a| a.name == name)
        .map_or(default, |a| a.f)
}

pub fn int_attr(name: &str, i: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Int as i32,
        i,
        ..pb::AttributeProto::default()
    }
}

/// The index of the node that outputs `name`.
pub fn producer(g: &GraphProto, name: &str) -> Option<usize> {
    g.node
        .iter()
        .position(|n| n.output.iter().any(|o| o == name))
}

/// How many node inputs and graph outputs read `name`.
pub fn uses(g: &GraphProto, name: &str) -> usize {
    let by_nodes = g.node.iter().flat_map(|n| &n.input).filter(|i| *i == name);
    let by_outputs = g.output.iter().filter(|o| o.name == name);
    by_nodes.count() + by_outputs.count()
}

pub fn f32_tensor(name: String, dims: &[usize], values: &[f32]) -> TensorProto {
    TensorProto {
        name,
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: FLOAT,
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..TensorProto::default()
    }
}

pub fn i64_tensor(name: String, values: &[i64]) -> TensorProto {
    TensorProto {
        name,
        dims: vec![values.len() as i64],
        data_type: INT64,
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..TensorProto::default()
    }
}

/// The version of the default ONNX operator set the model imports.
pub fn opset(model: &pb::ModelProto) -> i64 {
    model
        .opset_import
        .iter()
        .find(|o| o.domain.is_empty() || o.domain == "ai.onnx")
        .map_or(0, |o| o.version)
}

/// Removes the nodes none of whose outputs is read any more (by a node or
/// as a graph output), repeatedly, then the initializers nothing reads.
/// Returns how many nodes went.
pub fn prune_dead(g: &mut GraphProto) -> usize {
    let before = g.node.len();
    loop {
        let read: HashSet<&str> = g
            .node
            .iter()
            .flat_map(|n| n.input.iter().map(String::as_str))
            .chain(g.output.iter().map(|o| o.name.as_str()))
            .collect();
        let dead: Vec<usize> = g
            .node
            .iter()
            .enumerate()
            .filter(|(_, n)| !n.output.iter().any(|o| read.contains(o.as_str())))
            .map(|(i, _)| i)
            .collect();
        if dead.is_empty() {
            break;
        }
        for i in dead.into_iter().rev() {
            g.node.remove(i);
        }
    }
    let read: HashSet<String> = g
        .node
        .iter()
        .flat_map(|n| n.input.iter().cloned())
        .chain(g.output.iter().map(|o| o.name.clone()))
        .chain(g.input.iter().map(|i| i.name.clone()))
        .collect();
    g.initializer.retain(|t| read.contains(&t.name));
    before - g.node.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(op: &str, input: &[&str], output: &str) -> NodeProto {
        NodeProto {
            op_type: op.into(),
            input: input.iter().map(|s| s.to_string()).collect(),
            output: vec![output.into()],
            ..NodeProto::default()
        }
    }

    #[test]
    fn pruning_keeps_what_reaches_an_output() {
        let mut g = GraphProto {
            node: vec![
                node("Relu", &["x"], "a"),
                node("Neg", &["a"], "dead1"),
                node("Abs", &["dead1", "w_dead"], "dead2"),
                node("Exp", &["a", "w"], "y"),
            ],
            output: vec![pb::ValueInfoProto {
                name: "y".into(),
                ..pb::ValueInfoProto::default()
            }],
            initializer: vec![
                f32_tensor("w".into(), &[1], &[1.0]),
                f32_tensor("w_dead".into(), &[1], &[1.0]),
            ],
            ..GraphProto::default()
        };
        assert_eq!(prune_dead(&mut g), 2);
        let ops: Vec<&str> = g.node.iter().map(|n| n.op_type.as_str()).collect();
        assert_eq!(ops, ["Relu", "Exp"]);
        let inits: Vec<&str> = g.initializer.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(inits, ["w"]);
    }
}
