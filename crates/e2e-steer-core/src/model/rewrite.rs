//! An exact ONNX graph rewrite before tract loads a model: an EBM head that
//! scores every candidate against broadcast copies of the features, into
//! the split form (`models/README.md`, "EBM head").
//!
//! The head multiplies `[features | candidate]` rows by the first layer's
//! weights `W = [W_f | W_c]`: all 512 copies of the 1664 features. Split
//! along the concatenated axis, row `r` is `features . W_f + b + c_r . W_c`:
//! the features are multiplied once, and the candidates' term is a
//! constant. The rewrite computes it as
//!
//! `Transpose(T + Reshape(Gemm(features, W_f, b), [h, 1]))`
//!
//! with the constant `T = (candidates . W_c)^T`, `[h, rows]`: in that layout
//! the broadcast Add adds one value per row, which tract runs as a
//! vectorised by-scalar Add (a `[1, 100]` row broadcast over `[512, 100]`
//! runs element by element, 5x slower), and the Transpose folds into the
//! next layer's matrix product. A BatchNormalization that follows the layer
//! is a per-column affine map and is folded into `W_f`, `W_c` and `b`. It
//! is the same sum in another order: the outputs agree to float rounding
//! (`tests/parity_models.rs` checks them against onnxruntime on the
//! original graph).
//!
//! The head is found by following the graph back from a Gemm, on the
//! shapes and constants tract's analysis inferred (`facts.rs`), not on the
//! ops an exporter used to compute them:
//!
//! - **the join**: the Gemm's input is a Concat on the last axis, possibly
//!   through reshapes that only merge the leading axes into the rows
//!   (`[1, 512, 1665] -> [512, 1665]`);
//! - **the candidate column**: the Concat's input whose value is a
//!   constant, however the graph computes it (a stored column, or the
//!   reference export's Constant -> Expand -> Tile -> Reshape);
//! - **the features**: the other input, an Expand or a Tile of a value that
//!   is one row of `k_f` (every dimension 1 but the last), so every row of
//!   the expansion is that row.
//!
//! The first layer must be a plain Gemm (no transA, alpha = beta = 1) with
//! constant weights and a constant row bias. Anything else is left as it
//! is, and so is a join whose expansion is also read elsewhere.

use tract_onnx::pb::{self, GraphProto, NodeProto, TensorProto};

use super::facts::batch_norm_after;
use super::facts::Facts;
use super::proto::{attr_f, attr_i, f32_tensor, i64_tensor, int_attr, producer, prune_dead, uses};

/// Rewrites every EBM concat head of `graph`, then drops what only fed
/// them; returns how many heads.
pub fn split_concat_gemms(graph: &mut GraphProto, facts: &Facts) -> usize {
    let mut done = 0;
    while let Some(plan) = find(graph, facts) {
        apply(graph, plan);
        done += 1;
    }
    if done > 0 {
        prune_dead(graph);
    }
    done
}

/// Whether `graph` has a Gemm fed by a Concat (directly or through
/// reshapes): only then is the analysis worth running.
pub fn may_have_concat_heads(graph: &GraphProto) -> bool {
    graph
        .node
        .iter()
        .filter(|n| n.op_type == "Gemm" && !n.input.is_empty())
        .any(|n| join(graph, &n.input[0]).is_some())
}

/// One match: what the new nodes need.
struct Plan {
    gemm: usize,
    /// The BatchNormalization folded in, if the Gemm feeds one.
    bn: Option<usize>,
    /// The value the new nodes write: the Gemm's output, or the BN's.
    out: String,
    /// The features row and its shape, if it is not `[1, k_f]` already.
    features: String,
    features_shape: Option<[i64; 2]>,
    trans_b: bool,
    w_f: TensorProto,
    bias: TensorProto,
    /// The candidates' term `(candidates . W_c)^T`, `[h, rows]`.
    candidates_t: TensorProto,
    h: usize,
}

const RESHAPES: [&str; 4] = ["Reshape", "Flatten", "Squeeze", "Unsqueeze"];

/// The Concat that `name` comes from through single-use reshapes.
fn join(g: &GraphProto, name: &str) -> Option<usize> {
    let mut x = name;
    loop {
        if uses(g, x) != 1 {
            return None;
        }
        let p = producer(g, x)?;
        let n = &g.node[p];
        if !n.domain.is_empty() {
            return None;
        }
        match n.op_type.as_str() {
            "Concat" => return Some(p),
            op if RESHAPES.contains(&op) && !n.input.is_empty() => x = &n.input[0],
            _ => return None,
        }
    }
}

fn find(g: &GraphProto, facts: &Facts) -> Option<Plan> {
    g.node
        .iter()
        .enumerate()
        .find_map(|(i, n)| plan_for(g, facts, i, n))
}

fn plan_for(g: &GraphProto, facts: &Facts, gemm: usize, n: &NodeProto) -> Option<Plan> {
    if n.op_type != "Gemm" || !n.domain.is_empty() || n.input.len() < 2 || n.output.len() != 1 {
        return None;
    }
    let plain = attr_i(n, "transA", 0) == 0
        && attr_f(n, "alpha", 1.0) == 1.0
        && (n.input.len() < 3 || attr_f(n, "beta", 1.0) == 1.0);
    if !plain {
        return None;
    }
    let trans_b = attr_i(n, "transB", 0) != 0;
    // The weights, constant.
    let &[w0, w1] = facts.shape(&n.input[1])? else {
        return None;
    };
    let values = facts.f32s(&n.input[1])?;
    let (h, k) = if trans_b { (w0, w1) } else { (w1, w0) };
    // The rows: [rows, k], a Concat on the last axis, reshaped at most.
    let &[rows, k_a] = facts.shape(&n.input[0])? else {
        return None;
    };
    let c = &g.node[join(g, &n.input[0])?];
    let c_shape = facts.shape(&c.output[0])?;
    let rank = c_shape.len() as i64;
    let axis = attr_i(c, "axis", 0);
    let last_axis = rank >= 1 && (axis == rank - 1 || axis == -1);
    let lead: usize = c_shape[..c_shape.len().saturating_sub(1)].iter().product();
    if !last_axis || c.input.len() != 2 || k_a != k || c_shape.last() != Some(&k) || lead != rows {
        return None;
    }
    // The candidate column is the constant input, the features the other.
    let (cand, feat, features_first) =
        match (facts.is_const(&c.input[0]), facts.is_const(&c.input[1])) {
            (false, true) => (&c.input[1], &c.input[0], true),
            (true, false) => (&c.input[0], &c.input[1], false),
            _ => return None,
        };
    let k_c = *facts.shape(cand)?.last()?;
    let candidates = facts.f32s(cand)?;
    // The features: one row of k_f, expanded or tiled to every row.
    let k_f = k.checked_sub(k_c)?;
    let e = &g.node[producer(g, feat)?];
    let expands = (e.op_type == "Expand" || e.op_type == "Tile") && e.domain.is_empty();
    if !expands || uses(g, feat) != 1 || facts.shape(feat)?.last() != Some(&k_f) {
        return None;
    }
    let features = e.input.first()?;
    let f_shape = facts.shape(features)?;
    let one_row = f_shape.last() == Some(&k_f) && f_shape.iter().product::<usize>() == k_f;
    if !one_row || facts.is_const(features) || rows < 1 || k_c < 1 || k_f < 1 || h < 1 {
        return None;
    }
    if candidates.len() != rows * k_c || values.len() != h * k {
        return None;
    }
    // The bias stays on the features' Gemm, whose output is one row: it
    // must be a constant row bias ([h] or [1, h]).
    let bias: Vec<f32> = match n.input.get(2) {
        Some(b) if !b.is_empty() => {
            let row = matches!(facts.shape(b)?, [d] | [1, d] if *d == h);
            if !row {
                return None;
            }
            facts.f32s(b)?
        }
        _ => vec![0.0; h],
    };
    // A BatchNormalization after the layer is a per-column affine map: it
    // goes into the split weights and the bias.
    let out = &n.output[0];
    let bn = batch_norm_after(g, facts, out, h).filter(|(i, _, _)| *i > gemm);
    let (s, t) = match &bn {
        Some((_, s, t)) => (s.clone(), t.clone()),
        None => (vec![1.0; h], vec![0.0; h]),
    };
    // The logical [k, h] weight at (r, col), whatever W's layout, scaled.
    let weight = |row: usize, col: usize| {
        let w = if trans_b {
            values[col * k + row]
        } else {
            values[row * h + col]
        };
        (w as f64 * s[col]) as f32
    };
    let (f0, c0) = if features_first { (0, k_f) } else { (k_c, 0) };
    // W_f keeps the Gemm's layout; W_c is [k_c, h].
    let w_f: Vec<f32> = if trans_b {
        (0..h)
            .flat_map(|col| (0..k_f).map(move |r| (f0 + r, col)))
            .map(|(r, col)| weight(r, col))
            .collect()
    } else {
        (0..k_f)
            .flat_map(|r| (0..h).map(move |col| (f0 + r, col)))
            .map(|(r, col)| weight(r, col))
            .collect()
    };
    // (candidates . W_c)^T, in f64: a constant.
    let candidates_t: Vec<f32> = (0..h)
        .flat_map(|col| (0..rows).map(move |r| (r, col)))
        .map(|(r, col)| {
            let c = &candidates[r * k_c..(r + 1) * k_c];
            let sum: f64 = (0..k_c)
                .map(|i| c[i] as f64 * weight(c0 + i, col) as f64)
                .sum();
            sum as f32
        })
        .collect();
    let bias: Vec<f32> = (0..h)
        .map(|j| (bias[j] as f64 * s[j] + t[j]) as f32)
        .collect();
    let w_f_dims = if trans_b { [h, k_f] } else { [k_f, h] };
    let written = match &bn {
        Some((i, _, _)) => g.node[*i].output[0].clone(),
        None => out.clone(),
    };
    Some(Plan {
        gemm,
        bn: bn.map(|(i, _, _)| i),
        out: written,
        features: features.clone(),
        features_shape: (f_shape != [1, k_f]).then_some([1, k_f as i64]),
        trans_b,
        w_f: f32_tensor(format!("{out}.split.w_f"), &w_f_dims, &w_f),
        bias: f32_tensor(format!("{out}.split.bias"), &[h], &bias),
        candidates_t: f32_tensor(
            format!("{out}.split.candidates_t"),
            &[h, rows],
            &candidates_t,
        ),
        h,
    })
}

/// `features -> Gemm(W_f, b) -> [1, h] -> [h, 1]`, added to every column of
/// `T = (candidates . W_c)^T` (`[h, rows]`), transposed back to
/// `[rows, h]`.
fn apply(g: &mut GraphProto, p: Plan) {
    let gemm = &g.node[p.gemm];
    let out = gemm.output[0].clone();
    let name = if gemm.name.is_empty() {
        out.clone()
    } else {
        gemm.name.clone()
    };
    let mut new = Vec::new();
    let mut features = p.features;
    if let Some(shape) = p.features_shape {
        let shape_name = format!("{out}.split.features_shape");
        g.initializer.push(i64_tensor(shape_name.clone(), &shape));
        let row = format!("{out}.split.features_row");
        new.push(NodeProto {
            name: format!("{name}.split.features_row"),
            op_type: "Reshape".into(),
            input: vec![features, shape_name],
            output: vec![row.clone()],
            ..NodeProto::default()
        });
        features = row;
    }
    let mut gemm_f = gemm.clone();
    gemm_f.name = format!("{name}.split.features");
    gemm_f.input = vec![features, p.w_f.name.clone(), p.bias.name.clone()];
    gemm_f.output = vec![format!("{out}.split.features")];
    gemm_f.attribute.retain(|a| a.name != "transB");
    if p.trans_b {
        gemm_f.attribute.push(int_attr("transB", 1));
    }
    let column = format!("{out}.split.features_column");
    g.initializer
        .push(i64_tensor(column.clone() + "_shape", &[p.h as i64, 1]));
    let to_column = NodeProto {
        name: format!("{name}.split.features_column"),
        op_type: "Reshape".into(),
        input: vec![gemm_f.output[0].clone(), column.clone() + "_shape"],
        output: vec![column.clone()],
        ..NodeProto::default()
    };
    let add = NodeProto {
        name: format!("{name}.split.add"),
        op_type: "Add".into(),
        input: vec![p.candidates_t.name.clone(), column],
        output: vec![format!("{out}.split.rows_t")],
        ..NodeProto::default()
    };
    let rows = NodeProto {
        name: format!("{name}.split.rows"),
        op_type: "Transpose".into(),
        input: vec![add.output[0].clone()],
        output: vec![p.out],
        attribute: vec![pb::AttributeProto {
            name: "perm".into(),
            r#type: pb::attribute_proto::AttributeType::Ints as i32,
            ints: vec![1, 0],
            ..pb::AttributeProto::default()
        }],
        ..NodeProto::default()
    };
    new.extend([gemm_f, to_column, add, rows]);
    g.initializer.extend([p.w_f, p.bias, p.candidates_t]);
    // The BN (after the Gemm) goes first, then the Gemm makes way for the
    // new nodes: their inputs all come before it.
    if let Some(bn) = p.bn {
        g.node.remove(bn);
    }
    g.node.splice(p.gemm..=p.gemm, new).for_each(drop);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::load::onnx;
    use tract_onnx::pb;
    use tract_onnx::prelude::*;

    fn proto(name: &str) -> pb::ModelProto {
        let path = crate::repo_root().join("models/contract").join(name);
        onnx().proto_model_for_path(path).unwrap()
    }

    fn facts(m: &pb::ModelProto) -> Facts {
        Facts::of(&onnx(), m, None, &[1, 3, 68, 264]).unwrap()
    }

    /// Rewrites `m`'s graph with facts from `m` as it is.
    fn split(m: &mut pb::ModelProto) -> usize {
        let f = facts(m);
        split_concat_gemms(m.graph.as_mut().unwrap(), &f)
    }

    fn ops(g: &GraphProto) -> Vec<&str> {
        g.node.iter().map(|n| n.op_type.as_str()).collect()
    }

    fn dims(g: &GraphProto, suffix: &str) -> Option<Vec<i64>> {
        let t = g.initializer.iter().find(|t| t.name.ends_with(suffix));
        t.map(|t| t.dims.clone())
    }

    #[test]
    fn the_concat_head_is_split_and_nothing_else_is_touched() {
        let mut m = proto("ebm_concat.onnx");
        let before = ops(m.graph.as_ref().unwrap()).len();
        assert_eq!(split(&mut m), 1);
        let g = m.graph.as_ref().unwrap();
        let after = ops(g);
        assert!(
            !after.contains(&"Expand") && !after.contains(&"Concat"),
            "{after:?}"
        );
        assert_eq!(
            after.len(),
            before + 1,
            "Expand + Concat + Gemm -> Gemm + Reshape + Add + Transpose"
        );
        assert_eq!(dims(g, "split.w_f"), Some(vec![100, 1664]));
        assert_eq!(dims(g, "split.bias"), Some(vec![100]));
        assert_eq!(dims(g, "split.candidates_t"), Some(vec![100, 512]));
        for other in [
            "ebm.onnx",
            "regression.onnx",
            "mdn.onnx",
            "classification.onnx",
            "refform_mae.onnx",
            "refform_mdn.onnx",
        ] {
            let mut m = proto(other);
            let g = m.graph.clone();
            assert_eq!(split(&mut m), 0, "{other}");
            assert_eq!(m.graph, g, "{other} untouched");
        }
    }

    /// The reference export's form: the candidate column built by
    /// Constant -> Expand -> Tile -> Reshape, the features unsqueezed and
    /// expanded to a shape computed by Shape / ConstantOfShape / Where, the
    /// join reshaped from [1, 512, 1665] to [512, 1665] before the Gemm.
    #[test]
    fn the_reference_fusion_head_is_found_by_following_the_graph() {
        let mut m = proto("refform_ebm.onnx");
        let before = ops(m.graph.as_ref().unwrap()).len();
        assert!(may_have_concat_heads(m.graph.as_ref().unwrap()));
        assert_eq!(split(&mut m), 1);
        let g = m.graph.as_ref().unwrap();
        let after = ops(g);
        let count = |v: &[&str], op: &str| v.iter().filter(|o| **o == op).count();
        // The features' Expand (and its shape plumbing: Where, Equal), the
        // join and the first BatchNormalization (folded) are gone; the
        // candidate column stays for the angle's Gather.
        assert_eq!(count(&after, "Where"), 0, "{after:?}");
        assert_eq!(count(&after, "Equal"), 0, "{after:?}");
        assert_eq!(count(&after, "Expand"), 1, "the candidates' Expand stays");
        assert_eq!(count(&after, "BatchNormalization"), 1, "{after:?}");
        assert_eq!(count(&after, "Gemm"), 4);
        assert_eq!(count(&after, "Transpose"), 2, "the angle's and the split's");
        assert!(after.len() < before, "{} -> {}", before, after.len());
        assert_eq!(dims(g, "split.w_f"), Some(vec![100, 1664]));
        assert_eq!(dims(g, "split.candidates_t"), Some(vec![100, 512]));
        assert_eq!(dims(g, "split.features_shape"), Some(vec![2]));
        assert!(!may_have_concat_heads(g));
    }

    fn gemm(g: &GraphProto) -> usize {
        g.node.iter().position(|n| n.op_type == "Gemm").unwrap()
    }

    /// Near misses are left alone: a scaled Gemm, a per-candidate bias,
    /// candidates that are a graph input, features expanded along their own
    /// axis, an expansion that is also read elsewhere.
    #[test]
    fn near_misses_are_left_as_they_are() {
        for file in ["ebm_concat.onnx", "refform_ebm.onnx"] {
            let mut m = proto(file);
            let g = m.graph.as_mut().unwrap();
            let i = gemm(g);
            g.node[i].attribute.retain(|a| a.name != "alpha");
            g.node[i].attribute.push(pb::AttributeProto {
                name: "alpha".into(),
                r#type: pb::attribute_proto::AttributeType::Float as i32,
                f: 2.0,
                ..pb::AttributeProto::default()
            });
            assert_eq!(split(&mut m), 0, "{file}: alpha 2");

            let mut m = proto(file);
            let g = m.graph.as_mut().unwrap();
            let i = gemm(g);
            let bias = g.node[i].input[2].clone();
            let b = g.initializer.iter_mut().find(|t| t.name == bias).unwrap();
            *b = f32_tensor(bias, &[512, 100], &vec![0.5; 512 * 100]);
            assert_eq!(split(&mut m), 0, "{file}: per-candidate bias");
        }

        // The candidates as a second graph input (not a constant).
        let mut m = proto("ebm_concat.onnx");
        let g = m.graph.as_mut().unwrap();
        g.initializer.retain(|t| t.name != "candidates");
        let mut input = g.input[0].clone();
        input.name = "candidates".into();
        g.input.push(input);
        assert_eq!(split(&mut m), 0, "candidates as an input");

        // Features broadcast along the feature axis: one value per row.
        let mut m = proto("ebm_concat.onnx");
        let g = m.graph.as_mut().unwrap();
        let e = g.node.iter().position(|n| n.op_type == "Expand").unwrap();
        let src = g.node[e].input[0].clone();
        let slice = NodeProto {
            op_type: "Slice".into(),
            input: vec![src],
            output: vec!["one_feature".into()],
            attribute: vec![
                pb::AttributeProto {
                    name: "starts".into(),
                    r#type: pb::attribute_proto::AttributeType::Ints as i32,
                    ints: vec![0],
                    ..pb::AttributeProto::default()
                },
                pb::AttributeProto {
                    name: "ends".into(),
                    r#type: pb::attribute_proto::AttributeType::Ints as i32,
                    ints: vec![1],
                    ..pb::AttributeProto::default()
                },
                pb::AttributeProto {
                    name: "axes".into(),
                    r#type: pb::attribute_proto::AttributeType::Ints as i32,
                    ints: vec![1],
                    ..pb::AttributeProto::default()
                },
            ],
            ..NodeProto::default()
        };
        g.node[e].input[0] = "one_feature".into();
        g.node.insert(e, slice);
        assert_eq!(split(&mut m), 0, "features expanded along their axis");

        // The expansion also read elsewhere (here: as a graph output).
        let mut m = proto("ebm_concat.onnx");
        let g = m.graph.as_mut().unwrap();
        let e = g.node.iter().position(|n| n.op_type == "Expand").unwrap();
        let mut out = g.output[0].clone();
        out.name = g.node[e].output[0].clone();
        g.output.push(out);
        assert_eq!(split(&mut m), 0, "expansion read elsewhere");
    }

    fn run(m: &pb::ModelProto, x: &Tensor) -> Vec<Vec<f32>> {
        let model = onnx()
            .model_for_proto_model(m)
            .unwrap()
            .with_input_fact(0, f32::fact([1, 3, 68, 264]).into())
            .unwrap()
            .into_typed()
            .unwrap()
            .into_runnable()
            .unwrap();
        let out = model.run(tvec![x.clone().into_tvalue()]).unwrap();
        out.iter()
            .map(|o| {
                o.try_as_plain_ram()
                    .unwrap()
                    .as_slice::<f32>()
                    .unwrap()
                    .to_vec()
            })
            .collect()
    }

    /// The split graph computes the same outputs as the original, both run
    /// unoptimised by tract on the same inputs.
    #[test]
    fn the_split_head_gives_the_same_energies() {
        let values: Vec<f32> = (0..3 * 68 * 264)
            .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
            .collect();
        let x = Tensor::from_shape(&[1, 3, 68, 264], &values).unwrap();
        for file in ["ebm_concat.onnx", "refform_ebm.onnx"] {
            let original = proto(file);
            let mut split_m = original.clone();
            assert_eq!(split(&mut split_m), 1, "{file}");
            let (a, b) = (run(&original, &x), run(&split_m, &x));
            assert_eq!(a.len(), 2, "{file}: angle and energies");
            for (p, q) in a.iter().zip(&b) {
                let scale = p.iter().fold(1f32, |m, v| m.max(v.abs()));
                for (i, (u, v)) in p.iter().zip(q).enumerate() {
                    assert!((u - v).abs() <= 1e-5 * scale, "{file}: {i}: {u} vs {v}");
                }
            }
            assert!(a.iter().any(|o| o.len() == 512), "{file}: energies");
        }
    }
}
