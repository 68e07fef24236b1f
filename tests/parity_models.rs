//! Model reference checks: tract vs onnxruntime on every model file (20
//! random inputs, 1e-4), graph-decoded vs raw head + Rust decoding (same
//! angle), and typed errors for bad model files and parameters.
//! The onnxruntime checks need E2E_STEER_PYTHON.

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;

use common::*;
use e2e_steer::config::Params;
use e2e_steer::model::{
    decode, Distribution, Formulation, ModelError, ModelParams, OutputRef, SteeringModel,
};
use e2e_steer::preprocess::Preprocessor;
use rand::{Rng, SeedableRng};
use tract_onnx::prelude::*;

const N: usize = 20;
const LEN: usize = 3 * 68 * 264;

fn inputs() -> Vec<f32> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    (0..N * LEN).map(|_| rng.random::<f32>()).collect()
}

fn model_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("models/contract"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "onnx"))
        .collect();
    v.sort();
    assert!(v.len() >= 13, "expected the 13 model files, found {v:?}");
    v
}

fn params(name: &str) -> Params {
    Params::from_file(&root().join(format!("launch-configs/infer-{name}.yaml"))).unwrap()
}

/// All outputs of a model file with tract, read and optimised as the node
/// reads and optimises it (`split`: the EBM concat head split first).
fn tract_outputs(path: &std::path::Path, x: &[f32], split: bool) -> Vec<(String, Vec<f32>)> {
    let model = e2e_steer::model::onnx_model_for_path(path, &[1, 3, 68, 264], split)
        .unwrap()
        .with_input_fact(0, f32::fact([1, 3, 68, 264]).into())
        .unwrap()
        .into_typed()
        .unwrap();
    let names: Vec<String> = model
        .output_outlets()
        .unwrap()
        .iter()
        .map(|&o| {
            model
                .outlet_label(o)
                .map(str::to_owned)
                .unwrap_or_else(|| model.node(o.node).name.clone())
        })
        .collect();
    let (model, optimised) = e2e_steer::model::optimise(model, true, path);
    assert!(optimised, "{}: not optimised", path.display());
    let plan = model.into_runnable().unwrap();
    let mut all: Vec<(String, Vec<f32>)> = names.iter().map(|n| (n.clone(), Vec::new())).collect();
    for sample in x.chunks_exact(LEN) {
        let t = Tensor::from_shape(&[1, 3, 68, 264], sample).unwrap();
        let out = plan.run(tvec![t.into_tvalue()]).unwrap();
        for (slot, o) in all.iter_mut().zip(out.iter()) {
            slot.1
                .extend_from_slice(o.try_as_plain_ram().unwrap().as_slice::<f32>().unwrap());
        }
    }
    all
}

#[derive(serde::Deserialize)]
struct OrtOut {
    outputs: BTreeMap<String, Vec<Vec<f32>>>,
    /// In the graph's order.
    names: Vec<String>,
}

impl OrtOut {
    /// The name of the output `r` selects.
    fn name(&self, r: &OutputRef) -> String {
        match r {
            OutputRef::Position(i) => self.names[*i].clone(),
            OutputRef::Name(n) if n.is_empty() => self.names[0].clone(),
            OutputRef::Name(n) => n.clone(),
        }
    }
}

/// onnxruntime's outputs for the samples in `input`, `LEN` values each.
fn ort_outputs(file: &std::path::Path, input: &std::path::Path) -> OrtOut {
    let n = std::fs::metadata(input).unwrap().len() as usize / (4 * LEN);
    let json = run_tool(
        "ort_reference.py",
        &[
            file.to_str().unwrap(),
            input.to_str().unwrap(),
            &n.to_string(),
        ],
    );
    serde_json::from_str(&json).unwrap()
}

#[test]
fn tract_matches_onnxruntime_on_every_model_file() {
    let dir = tempfile::tempdir().unwrap();
    let x = inputs();
    let input = dir.path().join("x.f32");
    write_f32(&input, &x);
    for file in model_files() {
        let ort = ort_outputs(&file, &input);
        let mut ours = tract_outputs(&file, &x, true);
        assert_eq!(
            ours.len(),
            ort.outputs.len(),
            "{}: output count",
            file.display()
        );
        if file.ends_with("ebm_concat.onnx") || file.ends_with("refform_ebm.onnx") {
            // Unsplit, tract's full optimiser fails on it; the node's second
            // route (without tract's ConcatThenEinsum pass) must agree too.
            let unsplit = tract_outputs(&file, &x, false);
            ours.extend(
                unsplit
                    .into_iter()
                    .map(|(n, v)| (format!("{n} (unsplit)"), v)),
            );
        }
        for (name, values) in ours {
            let output = name.trim_end_matches(" (unsplit)");
            let reference: Vec<f32> = ort.outputs[output].iter().flatten().copied().collect();
            assert_eq!(
                values.len(),
                reference.len(),
                "{}: {name} length",
                file.display()
            );
            // Tolerance: 1e-4 relative to the output's scale (the largest
            // |value| of that output over all samples, at least 1).
            let scale = reference.iter().fold(1f32, |m, v| m.max(v.abs()));
            let (abs, at) = max_abs_diff(&values, &reference);
            let worst = abs / scale;
            eprintln!(
                "tract vs onnxruntime, {} `{name}`: {N} inputs, max |diff| {abs:.2e} (ref value {:.4}), output scale {scale:.3}, relative {worst:.2e}",
                file.file_name().unwrap().to_string_lossy(),
                reference[at]
            );
            assert!(worst <= 1e-4, "{}: {name}: {worst}", file.display());
        }
        // The node's decoded angle equals the decoding of onnxruntime's outputs.
        let stem = file
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .replace('_', "-");
        check_node_angles(&params(&stem).model, &ort, &x);
    }
}

/// `SteeringModel::infer` on every sample gives the angle onnxruntime's
/// outputs decode to (1e-4), and the model runs optimised.
fn check_node_angles(p: &ModelParams, ort: &OrtOut, x: &[f32]) {
    let grid = decode::Grid {
        min: -4.5,
        max: 4.5,
        n: 512,
    };
    let mut model = SteeringModel::load(p).unwrap();
    assert!(model.is_optimized(), "{}: not optimised", p.path.display());
    for (s, sample) in x.chunks_exact(LEN).enumerate() {
        let o = |r: &OutputRef| &ort.outputs[&ort.name(r)][s];
        let want = match model.formulation() {
            Formulation::Steering | Formulation::Regression => o(&p.output)[0],
            Formulation::Classification => {
                decode::classification_angle(&grid, o(&p.output)).unwrap()
            }
            Formulation::Ebm => decode::ebm_angle(&grid, o(&p.output)).unwrap(),
            Formulation::Mdn => {
                decode::mdn_angle(o(&p.mdn_weights_output), o(&p.mdn_means_output)).unwrap()
            }
        };
        let got = model.infer(sample).unwrap().angle_rad;
        assert!(
            (got - want).abs() <= 1e-4,
            "{} sample {s}: {got} vs onnxruntime {want}",
            p.path.display()
        );
    }
}

#[test]
fn graph_decoding_equals_raw_head_plus_node_decoding() {
    let x = inputs();
    let mut frames: Vec<Vec<f32>> = x.chunks_exact(LEN).map(<[f32]>::to_vec).collect();
    let mut pre = Preprocessor::new(&params("regression").preprocess).unwrap();
    for f in sample_frames() {
        frames.push(
            pre.process_encoded(&std::fs::read(f).unwrap())
                .unwrap()
                .to_vec(),
        );
    }
    for (graph, raw) in [
        ("regression", "regression-raw"),
        ("classification", "classification-logits"),
        ("mdn", "mdn-raw"),
        ("ebm", "ebm-energies"),
        ("ebm-concat", "ebm-energies"),
    ] {
        let mut g = SteeringModel::load(&params(graph).model).unwrap();
        let mut r = SteeringModel::load(&params(raw).model).unwrap();
        let mut distinct = std::collections::BTreeSet::new();
        for (i, f) in frames.iter().enumerate() {
            let a = g.infer(f).unwrap().angle_rad;
            let pr = r.infer(f).unwrap();
            assert_eq!(a, pr.angle_rad, "{graph} vs {raw}, input {i}");
            distinct.insert(a.to_bits());
            if graph == "ebm" {
                let pg = g.infer(f).unwrap();
                assert!(
                    matches!(pg.distribution, Distribution::Grid { .. }),
                    "ebm.onnx exposes energies"
                );
            }
        }
        // The check means something only if the angles vary.
        assert!(
            distinct.len() > 3,
            "{graph}: only {} distinct angles",
            distinct.len()
        );
    }
    // The node optimises every form, the concat one after splitting its head.
    for name in ["regression", "ebm", "ebm-concat"] {
        let m = SteeringModel::load(&params(name).model).unwrap();
        assert!(m.is_optimized(), "{name} runs unoptimised");
    }
}

#[test]
fn bad_model_files_and_contracts_are_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let model = |name: &str| root().join("models/contract").join(name);
    let base = |path: PathBuf, f: Formulation| ModelParams {
        path,
        formulation: f,
        ..ModelParams::default()
    };
    // Not an ONNX file.
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, b"this is not a protobuf").unwrap();
    let e = SteeringModel::load(&base(junk.clone(), Formulation::Steering)).unwrap_err();
    assert!(
        matches!(e, ModelError::Load { .. }) && e.to_string().contains("junk.onnx"),
        "{e}"
    );
    // Missing file.
    let e = SteeringModel::load(&base(dir.path().join("nope.onnx"), Formulation::Steering))
        .unwrap_err();
    assert!(matches!(e, ModelError::Load { .. }), "{e}");
    // Wrong input name.
    let e = SteeringModel::load(&ModelParams {
        input_name: "image".into(),
        ..base(model("regression.onnx"), Formulation::Steering)
    })
    .unwrap_err();
    assert!(
        matches!(e, ModelError::Input { .. }) && e.to_string().contains("`image`"),
        "{e}"
    );
    // Wrong input size.
    let e = SteeringModel::load(&ModelParams {
        input_width: 200,
        ..base(model("regression.onnx"), Formulation::Steering)
    })
    .unwrap_err();
    assert!(matches!(e, ModelError::Input { .. }), "{e}");
    // Formulation does not fit the outputs.
    for (file, f) in [
        ("regression.onnx", Formulation::Classification),
        ("classification_logits.onnx", Formulation::Steering),
        ("classification_logits.onnx", Formulation::Mdn),
        ("ebm_energies.onnx", Formulation::Regression),
    ] {
        let e = SteeringModel::load(&base(model(file), f)).unwrap_err();
        assert!(
            matches!(e, ModelError::Output { .. }),
            "{file} as {f:?}: {e}"
        );
        assert!(e.to_string().contains(file), "{e}");
    }
    let e = SteeringModel::load(&ModelParams {
        grid_n: 256,
        ..base(model("ebm_energies.onnx"), Formulation::Ebm)
    })
    .unwrap_err();
    assert!(e.to_string().contains("[1, 256]"), "{e}");
    // Wrong input length at run time.
    let mut m =
        SteeringModel::load(&base(model("regression.onnx"), Formulation::Steering)).unwrap();
    assert!(matches!(
        m.infer(&[0.0; 10]),
        Err(ModelError::InputLength { got: 10, .. })
    ));
    // Non-finite input propagates to a non-finite output: an error, never an angle.
    let nan = vec![f32::NAN; LEN];
    assert!(matches!(m.infer(&nan), Err(ModelError::NonFinite { .. })));
    assert!(m.infer(&vec![0.5; LEN]).is_ok());
}

/// The reference forms (numbered outputs, the MDN's Squeeze without axes,
/// the EBM's candidate-fusion head) decode like their plain twins: the
/// regression and classification forms carry the same weights (BatchNorm
/// folded into the convs), the EBM's angle is the grid value at the argmin
/// of its own energies. All load optimised.
#[test]
fn reference_forms_decode_like_their_twins() {
    let x = inputs();
    let frames: Vec<&[f32]> = x.chunks_exact(LEN).collect();
    let mut pairs = 0;
    for (form, twin, exact) in [
        ("refform-mae", "regression", false),
        ("refform-classifier", "classification", true),
    ] {
        let mut a = SteeringModel::load(&params(form).model).unwrap();
        let mut b = SteeringModel::load(&params(twin).model).unwrap();
        assert!(a.is_optimized(), "{form}");
        for f in &frames {
            let (p, q) = (a.infer(f).unwrap().angle_rad, b.infer(f).unwrap().angle_rad);
            if exact {
                assert_eq!(p, q, "{form} vs {twin}");
            } else {
                assert!((p - q).abs() <= 1e-5, "{form} vs {twin}: {p} vs {q}");
            }
            pairs += 1;
        }
    }
    assert_eq!(pairs, 2 * N);
    let mut mdn = SteeringModel::load(&params("refform-mdn").model).unwrap();
    assert!(mdn.is_optimized());
    let mut ebm = SteeringModel::load(&params("refform-ebm").model).unwrap();
    assert!(ebm.is_optimized());
    let grid = ebm.grid();
    let mut distinct = std::collections::BTreeSet::new();
    for f in &frames {
        assert!(mdn.infer(f).unwrap().angle_rad.is_finite());
        let p = ebm.infer(f).unwrap();
        let Distribution::Grid { values, .. } = p.distribution else {
            panic!("refform-ebm exposes its energies (energies_output: 1)");
        };
        assert_eq!(p.angle_rad, decode::ebm_angle(&grid, values).unwrap());
        distinct.insert(p.angle_rad.to_bits());
    }
    assert!(distinct.len() > 3, "{} distinct angles", distinct.len());
}

/// Outputs by name or by position; a miss names the outputs that exist.
#[test]
fn outputs_are_chosen_by_name_or_position() {
    let ebm = |output: OutputRef, energies: OutputRef| ModelParams {
        output,
        energies_output: energies,
        ..params("refform-ebm").model
    };
    let x = vec![0.5f32; LEN];
    let mut by_name = SteeringModel::load(&ebm(
        OutputRef::name("156"),
        OutputRef::name("onnx::ArgMin_132"),
    ))
    .unwrap();
    let mut by_position =
        SteeringModel::load(&ebm(OutputRef::Position(0), OutputRef::Position(1))).unwrap();
    let (a, b) = (by_name.infer(&x).unwrap(), by_position.infer(&x).unwrap());
    assert_eq!(a.angle_rad, b.angle_rad);
    assert!(matches!(b.distribution, Distribution::Grid { .. }));
    // The energies by position, decoded on the node's side.
    let mut energies = SteeringModel::load(&ModelParams {
        formulation: Formulation::Ebm,
        ..ebm(OutputRef::Position(1), OutputRef::default())
    })
    .unwrap();
    let c = energies.infer(&x).unwrap().angle_rad;
    assert!((c - a.angle_rad).abs() <= 1e-6, "{c} vs {}", a.angle_rad);

    let err = |p: ModelParams| SteeringModel::load(&p).unwrap_err().to_string();
    let e = err(ebm(OutputRef::name("157"), OutputRef::default()));
    assert!(
        e.contains("`157`")
            && e.contains("0: `156` [1, 1]")
            && e.contains("1: `onnx::ArgMin_132` [1, 512]"),
        "{e}"
    );
    let e = err(ebm(OutputRef::Position(2), OutputRef::default()));
    assert!(e.contains("position 2") && e.contains("`156`"), "{e}");
    // A number where a name was meant: the hint says to quote it.
    let e = err(ModelParams {
        output: OutputRef::Position(81),
        ..params("refform-classifier").model
    });
    assert!(e.contains("quote it"), "{e}");
    // The energies at the angle's position are no energies: left out.
    let mut same =
        SteeringModel::load(&ebm(OutputRef::Position(0), OutputRef::Position(0))).unwrap();
    assert!(matches!(
        same.infer(&x).unwrap().distribution,
        Distribution::None
    ));
}

/// The paper authors' own exports (not in the repository, no licence):
/// each loads optimised through its `launch-configs/reference/*.yaml` and
/// matches onnxruntime on every output (1e-4 of the output's scale) and in
/// the decoded angle, on the 20 random inputs and the four sample frames.
/// Run with the six files in a folder:
/// `E2E_STEER_REFERENCE_MODELS=DIR cargo test --test parity_models -- --ignored`.
#[test]
#[ignore = "needs the reference exports: E2E_STEER_REFERENCE_MODELS=DIR (models/README.md)"]
fn reference_exports_match_onnxruntime() {
    let dir = PathBuf::from(
        std::env::var_os("E2E_STEER_REFERENCE_MODELS")
            .expect("E2E_STEER_REFERENCE_MODELS: the folder with the six reference exports"),
    );
    let tmp = tempfile::tempdir().unwrap();
    let mut x = inputs();
    let mut pre = Preprocessor::new(&params("regression").preprocess).unwrap();
    for f in sample_frames() {
        x.extend_from_slice(pre.process_encoded(&std::fs::read(f).unwrap()).unwrap());
    }
    let input = tmp.path().join("x.f32");
    write_f32(&input, &x);
    let n = x.len() / LEN;
    for name in [
        "mae-s2",
        "classifier-512",
        "mdn-5-s1",
        "ebm-512-s1",
        "ebm-normal-1-s1",
        "ebm-spatial-0-s2",
    ] {
        let file = dir.join(format!("{name}.onnx"));
        let ort = ort_outputs(&file, &input);
        let ours = tract_outputs(&file, &x, true);
        assert_eq!(ours.len(), ort.names.len(), "{name}: output count");
        for (output, values) in ours {
            let reference: Vec<f32> = ort.outputs[&output].iter().flatten().copied().collect();
            let scale = reference.iter().fold(1f32, |m, v| m.max(v.abs()));
            let (abs, _) = max_abs_diff(&values, &reference);
            eprintln!(
                "tract vs onnxruntime, {name} `{output}`: {n} inputs, max |diff| {abs:.2e}, relative {:.2e}",
                abs / scale
            );
            assert!(abs / scale <= 1e-4, "{name} `{output}`: {}", abs / scale);
        }
        let cfg = root().join(format!("launch-configs/reference/{name}.yaml"));
        let mut p = Params::from_file(&cfg).unwrap().model;
        p.path = file;
        check_node_angles(&p, &ort, &x);
    }
}
