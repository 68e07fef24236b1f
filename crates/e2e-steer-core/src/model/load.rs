//! Reading an ONNX file as the node runs it (`models/README.md`, "How the
//! node loads a model"):
//!
//! 1. tract-onnx's parser, with Squeeze / Unsqueeze without `axes`
//!    resolved from inferred shapes (`axes.rs`);
//! 2. with `model.optimize`, the load-time rewrites of the protobuf, exact
//!    to float32 rounding: negligible weights flushed to zero
//!    (`negligible.rs`), the EBM concat head split (`rewrite.rs`) and
//!    few-channel convolutions split into kernel-row bands (`conv_bands.rs`),
//!    matched on what tract's analysis of the file inferred (`facts.rs`);
//! 3. the single input checked and fixed to f32 `[1, 3, H, W]`, the graph
//!    typed, then optimised by tract (`optimise`, with its fallbacks).
//!
//! `infer`, `run`, `replay` and the benches all load through here.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use tract_onnx::prelude::*;
use tract_onnx::tract_core::optim::Optimizer;
use tract_onnx::Onnx;

use super::facts::Facts;
use super::{axes, conv_bands, negligible, proto, rewrite, ModelError, ModelParams};

/// tract-onnx as the node configures it.
pub fn onnx() -> Onnx {
    let mut onnx = tract_onnx::onnx();
    axes::register(&mut onnx);
    onnx
}

/// Reads an ONNX file as `SteeringModel::load` does. With `rewrite`, the
/// load-time rewrites run first (logged). `input_shape` is the shape
/// the analysis behind the rewrites gives the single input.
pub fn onnx_model_for_path(
    path: &Path,
    input_shape: &[usize],
    rewrite: bool,
) -> TractResult<InferenceModel> {
    let onnx = onnx();
    let mut proto = onnx.proto_model_for_path(path)?;
    let dir = path.parent().and_then(Path::to_str);
    if rewrite {
        // A rewrite that panics (a defect) must not stop the node: it then
        // loads the graph as in the file.
        let mut rewritten = proto.clone();
        let attempt = catch_unwind(AssertUnwindSafe(|| {
            rewrites(&onnx, &mut rewritten, dir, input_shape)
        }));
        let done = match attempt {
            Ok(done) => {
                proto = rewritten;
                done
            }
            Err(panic) => {
                tracing::warn!(
                    model = %path.display(),
                    reason = %panic_message(panic),
                    "load-time rewrites failed; loading the graph as in the file"
                );
                Rewrites::default()
            }
        };
        if done.flushed > 0 {
            tracing::info!(
                model = %path.display(),
                weights = done.flushed,
                "negligible float32 weights (denormal, or below 2^-64 of their tensor's largest) \
                 flushed to zero (same outputs, no slow denormal arithmetic)"
            );
        }
        if done.heads > 0 {
            tracing::info!(
                model = %path.display(),
                heads = done.heads,
                "EBM concat head split into features and candidates (same energies, less work)"
            );
        }
        if done.conv_bands > 0 {
            tracing::info!(
                model = %path.display(),
                convs = done.conv_bands,
                "convolution split into kernel-row bands for tract's direct convolution"
            );
        }
    }
    let parsed = onnx.parse(&proto, dir)?;
    if !parsed.unresolved_inputs.is_empty() {
        return Err(TractError::msg(format!(
            "unresolved inputs: {:?}",
            parsed.unresolved_inputs
        )));
    }
    Ok(parsed.model)
}

/// What the load-time rewrites did.
#[derive(Debug, Default)]
struct Rewrites {
    flushed: usize,
    heads: usize,
    conv_bands: usize,
}

fn rewrites(
    onnx: &Onnx,
    proto: &mut tract_onnx::pb::ModelProto,
    dir: Option<&str>,
    input_shape: &[usize],
) -> Rewrites {
    let mut done = Rewrites {
        flushed: proto.graph.as_mut().map_or(0, negligible::flush_negligible),
        ..Rewrites::default()
    };
    let worth_facts = proto
        .graph
        .as_ref()
        .is_some_and(|g| rewrite::may_have_concat_heads(g) || conv_bands::may_have_bands(g));
    if !worth_facts {
        return done;
    }
    // One analysis for both: the head split renames nothing a band reads.
    let facts = match Facts::of(onnx, proto, dir, input_shape) {
        Ok(f) => f,
        Err(e) => {
            // The parse proper reports it.
            tracing::debug!(reason = %format!("{e:#}"), "no analysis for the rewrites");
            return done;
        }
    };
    let opset = proto::opset(proto);
    if let Some(g) = proto.graph.as_mut() {
        done.heads = rewrite::split_concat_gemms(g, &facts);
        done.conv_bands = conv_bands::split_conv_bands(g, &facts, opset);
    }
    done
}

/// The typed graph of `params.path` with its input fixed, before tract's
/// optimiser.
pub(super) fn typed(params: &ModelParams) -> Result<TypedModel, ModelError> {
    let path = params.path.clone();
    let load_err = |reason: String| ModelError::Load {
        path: path.clone(),
        reason,
    };
    params.validate().map_err(|e| load_err(e.to_string()))?;
    let input_shape = [1, 3, params.input_height, params.input_width];
    let mut model = onnx_model_for_path(&path, &input_shape, params.optimize)
        .map_err(|e| load_err(format!("{e:#}")))?;
    let inputs = model
        .input_outlets()
        .map_err(|e| load_err(format!("{e:#}")))?
        .to_vec();
    let input_name = |m: &InferenceModel, o: OutletId| m.node(o.node).name.clone();
    if inputs.len() != 1 || input_name(&model, inputs[0]) != params.input_name {
        let found: Vec<String> = inputs.iter().map(|&o| input_name(&model, o)).collect();
        return Err(ModelError::Input {
            path,
            expected: format!("one input named `{}`", params.input_name),
            found: format!("inputs {found:?}"),
        });
    }
    model
        .set_input_fact(0, f32::fact(input_shape).into())
        .map_err(|e| load_err(format!("{e:#}")))?;
    model.into_typed().map_err(|e| ModelError::Input {
        path: path.clone(),
        expected: format!("a graph that accepts f32 {input_shape:?}"),
        found: format!("{e:#}"),
    })
}

/// The graph the node runs for `params`: typed, rewritten and optimised as
/// `SteeringModel::load` does it, and whether tract's optimiser ran.
pub fn typed_model_for_path(params: &ModelParams) -> Result<(TypedModel, bool), ModelError> {
    Ok(optimise(typed(params)?, params.optimize, &params.path))
}

/// tract's optimiser as the node runs it (`model.optimize`), with the
/// fallbacks for graphs it cannot optimise in full: the model and whether
/// it was optimised. `path` is for the log.
pub fn optimise(typed: TypedModel, enabled: bool, path: &Path) -> (TypedModel, bool) {
    if !enabled {
        return (typed, false);
    }
    let attempt = catch_unwind(AssertUnwindSafe(|| typed.clone().into_optimized()));
    let why = match attempt {
        Ok(Ok(optimized)) => return (optimized, true),
        Ok(Err(e)) => format!("{e:#}"),
        Err(panic) => panic_message(panic),
    };
    // The concat form of the EBM head (`Concat(Expand(features),
    // candidates) -> Gemm`) trips tract's `ConcatThenEinsum` declutter
    // pass (it splits the Gemm along the concatenated axis, then cannot
    // substitute the broadcast half). Without that one pass, tract
    // declutters and compiles the rest as usual.
    let attempt = catch_unwind(AssertUnwindSafe(|| {
        let mut model = typed.clone();
        let mut declutter = Optimizer::declutter();
        declutter
            .passes
            .retain(|p| !format!("{p:?}").starts_with("ConcatThenEinsum"));
        declutter.optimize(&mut model)?;
        model.optimize()?;
        Ok::<_, TractError>(model)
    }));
    match attempt {
        Ok(Ok(optimized)) => {
            tracing::info!(
                model = %path.display(),
                reason = %first_line(&why),
                "tract's full optimiser failed; optimised without its ConcatThenEinsum pass"
            );
            return (optimized, true);
        }
        Ok(Err(e)) => {
            tracing::debug!(reason = %format!("{e:#}"), "second optimiser attempt failed")
        }
        Err(panic) => {
            tracing::debug!(reason = %panic_message(panic), "second optimiser attempt panicked")
        }
    }
    tracing::warn!(
        model = %path.display(),
        reason = %first_line(&why),
        "tract could not optimise the model; running it unoptimised (slower)"
    );
    (typed, false)
}

fn panic_message(panic: Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "panic".into())
}

/// tract's message can embed a dump of the whole patch: the first line.
fn first_line(why: &str) -> String {
    why.lines().next().unwrap_or("").chars().take(300).collect()
}
