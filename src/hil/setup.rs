//! A scenario file made ready to run: the road and its legs, the node's
//! parameters with the harness's overrides, the expert trajectory file the
//! node's speed control reads, and the world's parameters.

use crate::config::{CameraType, Params};
use crate::preprocess::PreprocessParams;
use crate::sim::scenario::Scenario;
use crate::sim::track::{both_directions_trajectory, Road};
use crate::sim::world::WorldParams;
use crate::sim::{generate, CameraParams, CameraPayload, CropRect, NodeCrop, RenderMode, Track};
use crate::speed::Trajectory;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The expert trajectory the harness writes into the output folder.
pub const EXPERT_CSV: &str = "expert.csv";
/// The node's intervention log in the output folder (real-time runs).
pub const INTERVENTION_LOG: &str = "interventions.jsonl";

/// A scenario with everything resolved.
pub struct Prepared {
    pub scenario: Scenario,
    pub scenario_path: PathBuf,
    pub road: Road,
    /// (track, lap) in driving order.
    pub legs: Vec<(Track, usize)>,
    /// The node's parameters, with the harness's overrides.
    pub params: Params,
    pub params_path: PathBuf,
    /// Both directions' expert trajectory (what the node's speed control reads).
    pub trajectory: Trajectory,
    pub world: WorldParams,
}

/// Reads `path` (relative paths inside resolve against its folder).
pub fn load_scenario(path: &Path) -> Result<Scenario> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read scenario {}", path.display()))?;
    Scenario::from_yaml_str(&text).map_err(|e| anyhow::anyhow!("scenario {}: {e}", path.display()))
}

fn resolve(base: &Path, p: &str) -> PathBuf {
    let pp = Path::new(p);
    if pp.is_absolute() {
        pp.to_path_buf()
    } else {
        base.join(pp)
    }
}

/// Builds the road of a scenario.
pub fn build_road(s: &Scenario, base: &Path) -> Result<Road> {
    if let Some(g) = &s.track.generator {
        return generate(g).context("track generator");
    }
    let Some(c) = &s.track.csv else {
        bail!("the scenario has no track");
    };
    let path = resolve(base, &c.path);
    let traj = Trajectory::from_csv_path(&path, 10)
        .with_context(|| format!("track CSV {}", path.display()))?;
    let name = path
        .file_stem()
        .map_or_else(|| "csv".to_string(), |n| n.to_string_lossy().into_owned());
    Road::from_trajectory(&name, &traj, c.style, c.lane_width_m, c.smooth_m)
        .with_context(|| format!("track from {}", path.display()))
}

/// Prepares `scenario_path` to run; `params_override` replaces the
/// scenario's node parameters file (`hil compare`). Writes the expert
/// trajectory and the effective node parameters into `out`.
pub fn prepare(
    scenario_path: &Path,
    params_override: Option<&Path>,
    out: &Path,
) -> Result<Prepared> {
    let scenario = load_scenario(scenario_path)?;
    let base = scenario_path.parent().unwrap_or(Path::new("."));
    let road = build_road(&scenario, base)?;
    let mut legs = Vec::new();
    for lap in 1..=scenario.laps {
        for &d in &scenario.directions {
            legs.push((road.track(d).context("track direction")?, lap));
        }
    }
    let mut dirs: Vec<&Track> = Vec::new();
    for (t, _) in &legs {
        if !dirs.iter().any(|d| d.direction == t.direction) {
            dirs.push(t);
        }
    }
    let trajectory =
        both_directions_trajectory(&dirs, 1.0).context("the expert trajectory of the track")?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let traj_path = out.join(EXPERT_CSV);
    let f = std::fs::File::create(&traj_path)
        .with_context(|| format!("cannot create {}", traj_path.display()))?;
    trajectory
        .write_csv(std::io::BufWriter::new(f), &traj_path)
        .context("writing the expert trajectory")?;

    let params_path = match params_override {
        Some(p) => p.to_path_buf(),
        None => resolve(base, &scenario.node_params),
    };
    let mut params = Params::from_file(&params_path)
        .with_context(|| format!("node parameters {}", params_path.display()))?;
    // the harness's overrides: speed control on the track's expert
    params.speed.enabled = true;
    params.speed.trajectory_file = Some(traj_path.to_string_lossy().into_owned());
    params.speed.target.scale = scenario.speed_fraction;
    params.io.intervention_log = out.join(INTERVENTION_LOG).to_string_lossy().into_owned();
    if scenario.camera.payload == CameraPayload::Raw {
        // the frames are sensor_msgs/Image: what the node would subscribe to
        params.io.camera_type = CameraType::Raw;
    }
    let cam = &scenario.camera;
    if cam.node_crop == NodeCrop::Fit {
        fit_node_crop(cam, &mut params.preprocess).with_context(|| {
            format!(
                "camera.node_crop: fit, with the crop of {}",
                params_path.display()
            )
        })?;
    }
    params.validate().with_context(|| {
        format!(
            "node parameters {} with the HIL overrides",
            params_path.display()
        )
    })?;
    let pre = &params.preprocess;
    if (pre.frame_width, pre.frame_height) != (cam.width_px, cam.height_px) {
        bail!(
            "the camera renders {}x{} but the node's preprocess expects {}x{} \
             (preprocess.frame_width/height in {}; scale the crop with it)",
            cam.width_px,
            cam.height_px,
            pre.frame_width,
            pre.frame_height,
            params_path.display()
        );
    }
    check_crop_rendered(cam, pre)?;
    let world = WorldParams {
        protocol: scenario.protocol,
        driver: scenario.driver,
        vista: scenario.vista,
        camera_period_ns: cam.period_ns(),
        camera_forward_m: cam.forward_m,
        pose_period_ns: (1e9 / scenario.pose_rate_hz).round() as u64,
        speed_fraction: scenario.speed_fraction,
        first_engage_s: scenario.first_engage_s,
        faults: scenario.faults.clone(),
        pacmod: crate::pacmod::SimParams {
            dbc_version: params.pacmod.dbc_version,
            ..crate::pacmod::SimParams::default()
        },
        ..WorldParams::default()
    };
    Ok(Prepared {
        scenario,
        scenario_path: scenario_path.to_path_buf(),
        road,
        legs,
        params,
        params_path,
        trajectory,
        world,
    })
}

/// `camera.node_crop: fit`: the node's crop mapped onto the camera's frame
/// ([`CameraParams::fit_crop`]), and the camera's frame size.
pub fn fit_node_crop(cam: &CameraParams, pre: &mut PreprocessParams) -> Result<()> {
    let crop = CropRect {
        top: pre.crop_top,
        bottom: pre.crop_bottom,
        left: pre.crop_left,
        right: pre.crop_right,
    };
    let fitted = cam
        .fit_crop(
            crop,
            (pre.frame_width, pre.frame_height),
            (pre.output_width, pre.output_height),
        )
        .with_context(|| {
            format!(
                "the crop rows {}..{}, columns {}..{} of {}x{} does not fit a {}x{} camera",
                crop.top,
                crop.bottom,
                crop.left,
                crop.right,
                pre.frame_width,
                pre.frame_height,
                cam.width_px,
                cam.height_px
            )
        })?;
    pre.frame_width = cam.width_px;
    pre.frame_height = cam.height_px;
    pre.crop_top = fitted.top;
    pre.crop_bottom = fitted.bottom;
    pre.crop_left = fitted.left;
    pre.crop_right = fitted.right;
    Ok(())
}

/// In the `crop` and `crop_low` modes only the camera's crop window is
/// rendered (grey outside): the node's crop must lie inside it, or the
/// model would be shown grey.
fn check_crop_rendered(cam: &CameraParams, pre: &PreprocessParams) -> Result<()> {
    if !matches!(cam.render, RenderMode::Crop | RenderMode::CropLow) {
        return Ok(());
    }
    let win = cam.crop_window();
    let inside = win.rows.start <= pre.crop_top
        && pre.crop_bottom <= win.rows.end
        && win.cols.start <= pre.crop_left
        && pre.crop_right <= win.cols.end;
    if !inside {
        bail!(
            "the node's crop (rows {}..{}, columns {}..{}) is not inside the window the \
             camera renders in {:?} mode (rows {:?}, columns {:?}: camera.crop_rows/crop_cols \
             scaled to {}x{}); render: full or half, or set camera.crop_rows/crop_cols to the node's crop",
            pre.crop_top,
            pre.crop_bottom,
            pre.crop_left,
            pre.crop_right,
            cam.render,
            win.rows,
            win.cols,
            cam.width_px,
            cam.height_px
        );
    }
    Ok(())
}

impl Prepared {
    /// The simulated duration a run should take (legs at the fraction of
    /// the expert's speed, plus the engage delays), s.
    pub fn expected_duration_s(&self) -> f64 {
        let mut t = 0.0;
        for (tr, _) in &self.legs {
            let mut s = tr.start_s_m();
            while s < tr.end_s_m() {
                let v = (self.scenario.speed_fraction * tr.expert_speed_m_s(s)).max(0.5);
                t += 1.0 / v;
                s += 1.0;
            }
            t += self.scenario.first_engage_s;
        }
        t
    }

    /// The run's time limit, s.
    pub fn max_duration_s(&self) -> f64 {
        if self.scenario.max_duration_s > 0.0 {
            self.scenario.max_duration_s
        } else {
            3.0 * self.expected_duration_s() + 30.0
        }
    }

    /// Total driven length of the legs, m.
    pub fn total_length_m(&self) -> f64 {
        self.legs.iter().map(|(t, _)| t.driven_length_m()).sum()
    }

    /// Writes the effective node parameters (ROS 2 params format) to
    /// `path`, in the output folder: the expert trajectory and the
    /// intervention log are named relative to it (so two runs into two
    /// folders write the same file; the node resolves the trajectory
    /// against the parameters file's folder, the log against its working
    /// directory).
    pub fn write_params(&self, path: &Path) -> Result<()> {
        #[derive(serde::Serialize)]
        struct Section<'a> {
            #[serde(rename = "ros__parameters")]
            ros_parameters: &'a Params,
        }
        let mut params = self.params.clone();
        params.speed.trajectory_file = Some(EXPERT_CSV.to_string());
        params.io.intervention_log = INTERVENTION_LOG.to_string();
        let mut map = std::collections::BTreeMap::new();
        map.insert(
            "e2e_steer",
            Section {
                ros_parameters: &params,
            },
        );
        let text = serde_yaml_ng::to_string(&map).context("serialising the node parameters")?;
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
    }
}
