//! An exact ONNX graph rewrite before tract loads a model: a convolution
//! over few input channels, split by kernel rows into bands that tract runs
//! with its direct convolution instead of im2col and a matrix product.
//!
//! tract 0.23 runs a float32 NCHW convolution as a direct spatial
//! convolution (`DirectSpatialConv`, vectorised along the output row) when
//! it takes at most 64 inputs per output point (input channels x kernel
//! area), its W stride is at most 2, and both input and output rows are at
//! least 128 wide (`tract-core` `Conv::can_direct_spatial`). Otherwise it
//! builds the im2col matrix lazily, one scalar load per element, which costs
//! more than the products when the layer has few output channels. PilotNet's
//! first layer (3 channels, 5x5, stride 2, 264 -> 130 wide) takes 75
//! inputs: tract ran it in 400-500 us, against 170 us for onnxruntime. As
//! kernel rows 0..3 and 3..5, each band a convolution of the input rows it
//! reads (45 and 30 inputs per point), tract runs the layer in 266-302 us:
//! about 230 us for the two bands, 15 us for the two row Slices, 24 us for
//! the Add and the LeakyRelu (`docs/performance.md`, section 7).
//!
//! `Conv(x, W, b)` becomes `Conv(Slice_rows(x), W_band0, b) + Conv(...)`:
//! the same sum over the kernel in another order, exact to float rounding.
//! A BatchNormalization after the Conv, which tract would fold into a
//! single Conv but not into a sum, is folded into the bands' weights.
//! Only plain cases: constant weights (and bias), float32, no padding,
//! dilation 1, one group, two bands at most; the rows of every band read
//! the input at the same stride as the original.

use tract_onnx::pb::{self, GraphProto, NodeProto};
use tract_onnx::tract_core::tract_linalg::routines::conv_w4_f32;

use super::facts::{batch_norm_after, Facts};
use super::proto::{f32_tensor, i64_tensor, producer};

/// tract 0.23.10's limits for its direct spatial convolution.
const MAX_INPUTS_PER_POINT: usize = 64;
const MIN_ROW: usize = 128;
const MAX_W_STRIDE: usize = 2;
const MAX_BANDS: usize = 2;

fn ints(n: &NodeProto, name: &str) -> Option<Vec<i64>> {
    n.attribute
        .iter()
        .find(|a| a.name == name)
        .map(|a| a.ints.clone())
}

/// Whether `graph` has a Conv this rewrite may split (then the facts are
/// worth computing): its weights' shape alone says so.
pub fn may_have_bands(graph: &GraphProto) -> bool {
    graph.node.iter().any(|n| {
        n.op_type == "Conv"
            && n.domain.is_empty()
            && n.input.get(1).is_some_and(|w| {
                let dims = graph.initializer.iter().find(|t| &t.name == w).map(|t| &t.dims);
                matches!(dims.map(Vec::as_slice), Some(&[_, c, kh, kw]) if bands(c as usize, kh as usize, kw as usize).is_some())
            })
    })
}

/// The kernel-row bands `(first row, rows)` for `c` channels and a
/// `kh x kw` kernel, if the whole kernel takes too many inputs per point
/// and at most `MAX_BANDS` bands each take few enough.
fn bands(c: usize, kh: usize, kw: usize) -> Option<Vec<(usize, usize)>> {
    if c == 0 || kh < 2 || kw == 0 || c * kh * kw <= MAX_INPUTS_PER_POINT {
        return None;
    }
    let max_rows = MAX_INPUTS_PER_POINT / (c * kw);
    if max_rows == 0 {
        return None;
    }
    let n = kh.div_ceil(max_rows);
    if n > MAX_BANDS {
        return None;
    }
    // Balanced, the larger bands first.
    let (base, extra) = (kh / n, kh % n);
    let mut out = Vec::new();
    let mut r0 = 0;
    for i in 0..n {
        let r = base + usize::from(i < extra);
        out.push((r0, r));
        r0 += r;
    }
    Some(out)
}

/// One match: the node and its geometry.
struct Plan {
    conv: usize,
    bands: Vec<(usize, usize)>,
    stride_h: usize,
    out_h: usize,
    weights: Vec<f32>,
    dims: [usize; 4],
    /// A BatchNormalization after the Conv, folded in: its index, and the
    /// new bias.
    bn: Option<(usize, Vec<f32>)>,
}

fn plan_for(g: &GraphProto, facts: &Facts, i: usize, n: &NodeProto) -> Option<Plan> {
    if n.op_type != "Conv" || !n.domain.is_empty() || n.input.len() < 2 || n.output.len() != 1 {
        return None;
    }
    let attr_s = |name: &str| {
        n.attribute
            .iter()
            .find(|a| a.name == name)
            .map(|a| String::from_utf8_lossy(&a.s).into_owned())
    };
    let group = n
        .attribute
        .iter()
        .find(|a| a.name == "group")
        .map_or(1, |a| a.i);
    let auto_pad = attr_s("auto_pad").unwrap_or_default();
    let zero_pads = ints(n, "pads").is_none_or(|p| p.iter().all(|&v| v == 0));
    let unit_dilations = ints(n, "dilations").is_none_or(|d| d.iter().all(|&v| v == 1));
    let plain = group == 1
        && (auto_pad.is_empty() || auto_pad == "NOTSET" || auto_pad == "VALID")
        && zero_pads
        && unit_dilations;
    if !plain || conv_w4_f32().is_none() {
        return None;
    }
    let &[o, c, kh, kw] = facts.shape(&n.input[1])? else {
        return None;
    };
    let &[_, c_in, h, w] = facts.shape(&n.input[0])? else {
        return None;
    };
    let &[_, _, out_h, out_w] = facts.shape(&n.output[0])? else {
        return None;
    };
    let strides = ints(n, "strides").unwrap_or_else(|| vec![1, 1]);
    let &[stride_h, stride_w] = strides.as_slice() else {
        return None;
    };
    let (stride_h, stride_w) = (
        usize::try_from(stride_h).ok()?,
        usize::try_from(stride_w).ok()?,
    );
    let wide = w >= MIN_ROW && out_w >= MIN_ROW && stride_w <= MAX_W_STRIDE;
    if c_in != c || !wide || o % 4 != 0 || h < kh || stride_h == 0 || out_h == 0 {
        return None;
    }
    let bias = match n.input.get(2) {
        Some(b) if !b.is_empty() => facts.f32s(b).filter(|v| v.len() == o)?,
        _ => vec![0.0; o],
    };
    // The input must not be a constant: tract folds a constant Conv anyway.
    if facts.is_const(&n.input[0]) || producer(g, &n.input[1]).is_some() {
        return None;
    }
    let mut weights = facts.f32s(&n.input[1])?;
    let bands = bands(c, kh, kw)?;
    // tract folds a BatchNormalization into the Conv before it, but not
    // into a sum of bands: fold it here.
    let bn = batch_norm_after(g, facts, &n.output[0], o)
        .filter(|(b, _, _)| *b > i)
        .map(|(b, s, t)| {
            let per_oc = weights.len() / o;
            for (oc, chunk) in weights.chunks_exact_mut(per_oc).enumerate() {
                for w in chunk {
                    *w = (*w as f64 * s[oc]) as f32;
                }
            }
            let bias: Vec<f32> = (0..o)
                .map(|oc| (bias[oc] as f64 * s[oc] + t[oc]) as f32)
                .collect();
            (b, bias)
        });
    Some(Plan {
        conv: i,
        bands,
        stride_h,
        out_h,
        weights,
        dims: [o, c, kh, kw],
        bn,
    })
}

/// Splits every eligible Conv of `graph` into kernel-row bands; returns how
/// many.
pub fn split_conv_bands(graph: &mut GraphProto, facts: &Facts, opset: i64) -> usize {
    let plans: Vec<Plan> = graph
        .node
        .iter()
        .enumerate()
        .filter_map(|(i, n)| plan_for(graph, facts, i, n))
        .collect();
    let done = plans.len();
    // From the last, so the indices of the others stay valid.
    for p in plans.into_iter().rev() {
        apply(graph, p, opset);
    }
    done
}

fn apply(g: &mut GraphProto, p: Plan, opset: i64) {
    let conv = g.node[p.conv].clone();
    // The last Add writes the Conv's output, or the folded BN's.
    let written = match &p.bn {
        Some((b, _)) => g.node[*b].output[0].clone(),
        None => conv.output[0].clone(),
    };
    let y = conv.output[0].clone();
    let bias = match &p.bn {
        Some((_, bias)) => {
            let name = format!("{y}.bias");
            g.initializer
                .push(f32_tensor(name.clone(), &[bias.len()], bias));
            Some(name)
        }
        None => conv.input.get(2).filter(|b| !b.is_empty()).cloned(),
    };
    let name = if conv.name.is_empty() {
        y.clone()
    } else {
        conv.name.clone()
    };
    let [o, c, kh, kw] = p.dims;
    let mut new = Vec::new();
    let mut parts = Vec::new();
    for (j, &(r0, r)) in p.bands.iter().enumerate() {
        // The input rows band j reads: r0 + stride * out_row + 0..r.
        let rows_end = r0 + p.stride_h * (p.out_h - 1) + r;
        let x = format!("{y}.band{j}.input");
        new.push(slice_rows(
            g,
            opset,
            &format!("{name}.band{j}.rows"),
            [&conv.input[0], &x],
            (r0, rows_end),
        ));
        let w: Vec<f32> = (0..o)
            .flat_map(|oc| (0..c).map(move |ic| (oc, ic)))
            .flat_map(|(oc, ic)| (r0..r0 + r).map(move |ky| (oc, ic, ky)))
            .flat_map(|(oc, ic, ky)| (0..kw).map(move |kx| ((oc * c + ic) * kh + ky) * kw + kx))
            .map(|idx| p.weights[idx])
            .collect();
        let w_name = format!("{y}.band{j}.weight");
        g.initializer
            .push(f32_tensor(w_name.clone(), &[o, c, r, kw], &w));
        let mut band = conv.clone();
        band.name = format!("{name}.band{j}");
        band.input = vec![x, w_name];
        if j == 0 {
            band.input.extend(bias.clone());
        }
        band.output = vec![format!("{y}.band{j}")];
        band.attribute.retain(|a| a.name != "kernel_shape");
        band.attribute.push(pb::AttributeProto {
            name: "kernel_shape".into(),
            r#type: pb::attribute_proto::AttributeType::Ints as i32,
            ints: vec![r as i64, kw as i64],
            ..pb::AttributeProto::default()
        });
        parts.push(band.output[0].clone());
        new.push(band);
    }
    let mut sum = parts[0].clone();
    for (j, part) in parts.iter().enumerate().skip(1) {
        let out = if j + 1 == parts.len() {
            written.clone()
        } else {
            format!("{y}.sum{j}")
        };
        new.push(NodeProto {
            name: format!("{name}.sum{j}"),
            op_type: "Add".into(),
            input: vec![sum, part.clone()],
            output: vec![out.clone()],
            ..NodeProto::default()
        });
        sum = out;
    }
    if let Some((b, _)) = p.bn {
        g.node.remove(b);
    }
    g.node.splice(p.conv..=p.conv, new).for_each(drop);
}

/// `Slice` of the rows `start..end` of an NCHW tensor, in the form the
/// model's opset reads: attributes before opset 10, inputs from it on.
fn slice_rows(
    g: &mut GraphProto,
    opset: i64,
    name: &str,
    [x, out]: [&str; 2],
    (start, end): (usize, usize),
) -> NodeProto {
    let mut node = NodeProto {
        name: name.into(),
        op_type: "Slice".into(),
        input: vec![x.into()],
        output: vec![out.into()],
        ..NodeProto::default()
    };
    let values = [("starts", start as i64), ("ends", end as i64), ("axes", 2)];
    for (key, v) in values {
        if opset < 10 {
            node.attribute.push(pb::AttributeProto {
                name: key.into(),
                r#type: pb::attribute_proto::AttributeType::Ints as i32,
                ints: vec![v],
                ..pb::AttributeProto::default()
            });
        } else {
            let t = format!("{out}.{key}");
            g.initializer.push(i64_tensor(t.clone(), &[v]));
            node.input.push(t);
        }
    }
    node
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::load::onnx;
    use crate::model::{typed_model_for_path, ModelParams};
    use tract_onnx::prelude::*;

    fn models(name: &str) -> std::path::PathBuf {
        crate::repo_root().join("models/contract").join(name)
    }

    fn proto(name: &str) -> pb::ModelProto {
        onnx().proto_model_for_path(models(name)).unwrap()
    }

    fn split(m: &mut pb::ModelProto) -> usize {
        let f = Facts::of(&onnx(), m, None, &[1, 3, 68, 264]).unwrap();
        split_conv_bands(m.graph.as_mut().unwrap(), &f, 9)
    }

    fn count(g: &GraphProto, op: &str) -> usize {
        g.node.iter().filter(|n| n.op_type == op).count()
    }

    #[test]
    fn the_band_sizes_fit_the_direct_convolution() {
        assert_eq!(bands(3, 5, 5), Some(vec![(0, 3), (3, 2)]));
        assert_eq!(bands(2, 5, 5), None, "50 inputs per point: direct already");
        assert_eq!(bands(6, 5, 5), None, "30 per row: three bands");
        assert_eq!(bands(3, 7, 5), Some(vec![(0, 4), (4, 3)]));
        assert_eq!(bands(3, 7, 3), None, "63 inputs per point: direct already");
        assert_eq!(bands(24, 5, 5), None);
    }

    /// PilotNet's first layer (3 channels, 5x5, stride 2) is split in two,
    /// its BatchNormalization folded in; the other layers are left alone.
    #[test]
    fn the_first_conv_is_split_into_two_bands() {
        for (file, bn) in [("regression.onnx", true), ("refform_mae.onnx", false)] {
            let mut m = proto(file);
            let (convs, bns) = {
                let g = m.graph.as_ref().unwrap();
                (count(g, "Conv"), count(g, "BatchNormalization"))
            };
            assert_eq!(split(&mut m), 1, "{file}");
            let g = m.graph.as_ref().unwrap();
            assert_eq!(count(g, "Conv"), convs + 1, "{file}");
            assert_eq!(count(g, "Slice"), 2, "{file}");
            assert_eq!(
                count(g, "BatchNormalization"),
                bns - usize::from(bn),
                "{file}"
            );
            let kernels: Vec<Vec<i64>> = g
                .node
                .iter()
                .filter(|n| n.op_type == "Conv")
                .take(2)
                .map(|n| ints(n, "kernel_shape").unwrap())
                .collect();
            assert_eq!(kernels, [vec![3, 5], vec![2, 5]], "{file}");
        }
    }

    #[test]
    fn near_misses_are_left_as_they_are() {
        let first_conv = |g: &mut GraphProto| -> usize {
            g.node.iter().position(|n| n.op_type == "Conv").unwrap()
        };
        let set = |n: &mut NodeProto, name: &str, ints: Vec<i64>| {
            n.attribute.retain(|a| a.name != name);
            n.attribute.push(pb::AttributeProto {
                name: name.into(),
                r#type: pb::attribute_proto::AttributeType::Ints as i32,
                ints,
                ..pb::AttributeProto::default()
            });
        };
        let mut m = proto("refform_mae.onnx");
        let g = m.graph.as_mut().unwrap();
        let i = first_conv(g);
        set(&mut g.node[i], "pads", vec![1, 1, 1, 1]);
        assert_eq!(split(&mut m), 0, "padded");

        let mut m = proto("refform_mae.onnx");
        let g = m.graph.as_mut().unwrap();
        let i = first_conv(g);
        set(&mut g.node[i], "dilations", vec![2, 1]);
        assert_eq!(split(&mut m), 0, "dilated");

        // A W stride of 3: the direct convolution would not take the bands.
        let mut m = proto("refform_mae.onnx");
        let g = m.graph.as_mut().unwrap();
        let i = first_conv(g);
        set(&mut g.node[i], "strides", vec![2, 3]);
        g.node.truncate(i + 1);
        g.output[0].name = g.node[i].output[0].clone();
        g.output[0].r#type = None;
        assert_eq!(split(&mut m), 0, "W stride 3");
    }

    fn run(m: &pb::ModelProto, x: &Tensor) -> Vec<f32> {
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
        out[0]
            .try_as_plain_ram()
            .unwrap()
            .as_slice::<f32>()
            .unwrap()
            .to_vec()
    }

    /// Same outputs (tract, unoptimised), and tract runs both bands as its
    /// direct convolution once optimised (this fails if a tract upgrade
    /// moves the limits the split is sized for).
    #[test]
    fn the_bands_give_the_same_outputs_and_run_direct() {
        let values: Vec<f32> = (0..3 * 68 * 264)
            .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
            .collect();
        let x = Tensor::from_shape(&[1, 3, 68, 264], &values).unwrap();
        for file in ["regression.onnx", "refform_mae.onnx"] {
            let original = proto(file);
            let mut banded = original.clone();
            assert_eq!(split(&mut banded), 1);
            let (a, b) = (run(&original, &x), run(&banded, &x));
            assert!(
                (a[0] - b[0]).abs() <= 1e-5 * a[0].abs().max(1.0),
                "{file}: {a:?} vs {b:?}"
            );
        }
        if conv_w4_f32().is_none() {
            return; // no direct convolution on this CPU: nothing is split
        }
        let params = ModelParams {
            path: models("refform_mae.onnx"),
            ..ModelParams::default()
        };
        let (typed, optimised) = typed_model_for_path(&params).unwrap();
        assert!(optimised);
        let direct = typed
            .nodes()
            .iter()
            .filter(|n| n.op().name() == "DirectSpatialConv")
            .count();
        assert_eq!(direct, 2, "both bands run as tract's direct convolution");
    }
}
