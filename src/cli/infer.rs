//! `e2e-steer infer --params FILE IMAGE...`: one JSON line per image.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use e2e_steer::config::Params;
use e2e_steer::model::{Distribution, SteeringModel};

#[derive(Args, Debug)]
pub struct InferArgs {
    /// ROS 2 parameters file (e.g. launch-configs/infer-regression.yaml).
    #[arg(long)]
    params: PathBuf,
    /// JPEG or PNG camera frames.
    #[arg(required = true)]
    images: Vec<PathBuf>,
}

pub fn run(args: &InferArgs) -> anyhow::Result<()> {
    let params = Params::from_file(&args.params)?;
    let mut pre = e2e_steer::workers::preprocessor(&params.preprocess)
        .context("pre-processing parameters")?;
    let mut model = SteeringModel::load(&params.model)?;
    let optimized = model.is_optimized();
    let mut failed = 0usize;
    for image in &args.images {
        let bytes =
            std::fs::read(image).with_context(|| format!("{}: cannot read", image.display()))?;
        let t0 = Instant::now();
        let tensor = match pre.process_encoded(&bytes) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("{}: {e}", image.display());
                failed += 1;
                continue;
            }
        };
        let t1 = Instant::now();
        let pred = model
            .infer(tensor)
            .with_context(|| format!("{}: inference", image.display()))?;
        let t2 = Instant::now();
        let modes = pred.distribution.top_modes(3);
        let mut line = serde_json::json!({
            "image": image.display().to_string(),
            "angle_rad": pred.angle_rad,
            "angle_deg": pred.angle_rad.to_degrees(),
            "formulation": params.model.formulation.name(),
            "model": params.model.path.display().to_string(),
            "optimized": optimized,
            "jpeg_decoder": params.preprocess.jpeg_decoder.name(),
            // rows decoded by restart-marker band (null: no restart markers)
            "jpeg_restart_band": pre.last_restart_band().map(|b| [b.first_row, b.first_row + b.rows]),
            "preprocess_us": (t1 - t0).as_micros() as u64,
            "inference_us": (t2 - t1).as_micros() as u64,
        });
        if !matches!(pred.distribution, Distribution::None) {
            line["top_modes"] = serde_json::to_value(&modes)?;
        }
        println!("{line}");
    }
    if failed > 0 {
        anyhow::bail!(
            "{failed} of {} images could not be decoded",
            args.images.len()
        );
    }
    Ok(())
}
