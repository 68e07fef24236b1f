//! One scenario, in process (`--fast`), into its output folder: prepare,
//! run, score, write. The CLI and the tests call this.

use super::fast::{FastRun, ROS_EPOCH_NS, T0_NS};
use super::outputs::{write_all, RunInfo, RunOutput};
use super::setup::{prepare, Prepared};
use crate::sim::Scores;
use anyhow::Result;
use std::path::Path;

/// What a `--fast` run gives back besides its files.
pub struct FastSummary {
    pub prepared: Prepared,
    pub info: RunInfo,
    pub scores: Scores,
    pub sim_s: f64,
    pub wall_s: f64,
    pub rendered: u64,
}

impl FastSummary {
    /// Simulated seconds per wall-clock second.
    pub fn x_real_time(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.sim_s / self.wall_s
        } else {
            0.0
        }
    }
}

fn monotonic_ns() -> impl FnMut() -> u64 {
    let t0 = std::time::Instant::now();
    move || t0.elapsed().as_nanos() as u64
}

/// Runs `scenario` (node parameters `params`, or the scenario's) into
/// `out`; `progress` gets the share of the track driven.
pub fn run_fast(
    scenario: &Path,
    params: Option<&Path>,
    out: &Path,
    progress: &mut dyn FnMut(f64),
) -> Result<FastSummary> {
    let prep = prepare(scenario, params, out)?;
    run_prepared(prep, out, progress)
}

/// Runs a prepared scenario into `out`.
pub fn run_prepared(
    prep: Prepared,
    out: &Path,
    progress: &mut dyn FnMut(f64),
) -> Result<FastSummary> {
    prep.write_params(&out.join("node-params.yaml"))?;
    let run = FastRun::new(&prep, Box::new(monotonic_ns()))?;
    let o = run.run(progress)?;
    let info = RunInfo::new(&prep, "fast", o.latency_model.clone());
    let timing = serde_json::json!({
        "simulated_s": o.sim_s,
        "wall_s": o.wall_s,
        "x_real_time": if o.wall_s > 0.0 { o.sim_s / o.wall_s } else { 0.0 },
        "frames_rendered": o.rendered,
        "frames_not_rendered": o.skipped_render,
        "stuck_deadlines": o.stuck_deadlines,
        "stages": o.stages.to_json(o.wall_s),
    });
    let ro = RunOutput {
        info: info.clone(),
        record: &o.record,
        frames: &o.frames,
        can_tx: &o.can_tx,
        camera: &o.camera,
        ros_offset_ns: ROS_EPOCH_NS,
        timing,
    };
    let _ = T0_NS;
    let scores = write_all(&prep, &ro, out)?;
    Ok(FastSummary {
        prepared: prep,
        info,
        scores,
        sim_s: o.sim_s,
        wall_s: o.wall_s,
        rendered: o.rendered,
    })
}
