//! A rosbag2 recording through the [`ReplayEngine`]: the file adapter.
//! Opens the model and pre-processor from the node's parameters, selects
//! the topics and the time slice, feeds the messages in log-time order and
//! reports progress in recording time.

use super::engine::{
    perception_step, EngineOptions, PrecomputedStep, ReplayEngine, ReplayOutput, StepOracle,
};
use crate::bag::{self, BagError, BagMessage, BagReader, MessageFilter};
use crate::config::Params;
use crate::model::{ModelError, SteeringModel};
use crate::msgs::{CompressedImage, Image, RosType};
use crate::node::Perception;
use crate::node::{
    CompressedCodec, Frame, FrameId, FrameMeta, FrameRateGate, PayloadKind, RawEncoding,
};

use crate::time::{MonoTime, RosTime};
use std::cell::RefCell;
use std::collections::{HashMap, HashSet, VecDeque};
use std::path::Path;
use std::rc::Rc;
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

/// Which part of the recording to replay, relative to its first message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReplaySlice {
    pub start_offset_ns: u64,
    /// `None`: to the end.
    pub duration_ns: Option<u64>,
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error("model {path}: {source}")]
    Model {
        path: String,
        #[source]
        source: ModelError,
    },
    #[error("pre-processor: {0}")]
    Preprocess(String),
    #[error("speed: expert trajectory: {0}")]
    Trajectory(String),
    #[error("{bag}: no camera topic {topic:?} (topics in the bag: {available})")]
    MissingCameraTopic {
        bag: String,
        topic: String,
        available: String,
    },
    #[error("{bag}: topic {topic:?} has type {got}, expected {expected}")]
    WrongTopicType {
        bag: String,
        topic: String,
        got: String,
        expected: &'static str,
    },
    #[error("{bag}: the slice starting {start_s:.3} s after the first message is past the recording's end ({duration_s:.3} s)")]
    EmptySlice {
        bag: String,
        start_s: f64,
        duration_s: f64,
    },
}

/// Builds the perception half from the parameters (loads the ONNX model).
pub fn perception_from_params(params: &Params) -> Result<Perception, ReplayError> {
    let pre = crate::workers::preprocessor(&params.preprocess)
        .map_err(|e| ReplayError::Preprocess(e.to_string()))?;
    let model = SteeringModel::load(&params.model).map_err(|source| ReplayError::Model {
        path: params.model.path.display().to_string(),
        source,
    })?;
    Ok(Perception::new(pre, model, params.node.max_frame_age_ns()))
}

/// The perception half on the timeline, and those of the threads that
/// compute ahead (none: everything on the timeline thread).
pub struct PerceptionHalves {
    pub timeline: Perception,
    pub workers: Vec<Perception>,
}

impl PerceptionHalves {
    /// Loads the model `1 + threads` times.
    pub fn from_params(params: &Params, threads: usize) -> Result<Self, ReplayError> {
        Ok(Self {
            timeline: perception_from_params(params)?,
            workers: (0..threads)
                .map(|_| perception_from_params(params))
                .collect::<Result<_, _>>()?,
        })
    }
}

/// The longitudinal core exactly as the live node builds it.
pub fn speed_from_params(params: &Params) -> Result<Option<crate::speed::SpeedCore>, ReplayError> {
    if !params.speed.enabled {
        return Ok(None);
    }
    let file = params.speed.trajectory_file.clone().unwrap_or_default();
    let traj = crate::speed::Trajectory::from_csv_path(Path::new(&file), params.speed.min_points)
        .map_err(|e| ReplayError::Trajectory(e.to_string()))?;
    crate::speed::SpeedCore::new(params.speed.clone(), &traj)
        .map(Some)
        .map_err(|e| ReplayError::Trajectory(e.to_string()))
}

/// Checks that the topics exist with types the engine reads.
fn check_topics(reader: &BagReader, opts: &EngineOptions) -> Result<(), ReplayError> {
    let bag = reader.path().display().to_string();
    let t = &opts.topics;
    let Some(cam) = reader.topic(&t.camera) else {
        return Err(ReplayError::MissingCameraTopic {
            bag,
            topic: t.camera.clone(),
            available: reader
                .topics()
                .iter()
                .map(|t| format!("{} [{}]", t.name, t.ros_type))
                .collect::<Vec<_>>()
                .join(", "),
        });
    };
    let wrong = |topic: &str, got: &str, expected: &'static str| ReplayError::WrongTopicType {
        bag: bag.clone(),
        topic: topic.into(),
        got: got.into(),
        expected,
    };
    if cam.ros_type != "sensor_msgs/msg/CompressedImage" && cam.ros_type != "sensor_msgs/msg/Image"
    {
        return Err(wrong(
            &t.camera,
            &cam.ros_type,
            "sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image",
        ));
    }
    let optional = [
        (Some(t.can.as_str()), "can_msgs/msg/Frame"),
        (Some(t.pose.as_str()), "geometry_msgs/msg/PoseStamped"),
        (t.steering.as_deref(), "std_msgs/msg/Float64"),
    ];
    for (topic, expected) in optional {
        if let Some(info) = topic.and_then(|n| reader.topic(n)) {
            if info.ros_type != expected {
                return Err(wrong(&info.name, &info.ros_type, expected));
            }
        }
    }
    Ok(())
}

/// How far (log time) the reader runs ahead of the timeline, so that the
/// frames the inference loop will take are known and computed in advance.
const LOOKAHEAD_NS: u64 = 500_000_000;
/// A worker result not arriving within this is computed on the timeline
/// thread instead (a safety net; a step takes milliseconds).
const RESULT_TIMEOUT: Duration = Duration::from_secs(30);

/// Replays `slice` of the recording through the node core.
///
/// `perception.timeline` (built by [`perception_from_params`]; loading the
/// model is left to the caller so that replay time can be measured without
/// it) runs on the timeline. Each of `perception.workers` (more perception
/// halves from the same parameters) computes ahead, on its own thread, the steps of frames that
/// the inference loop will certainly take (known from the times alone: see
/// [`Planner`]); the timeline uses those results, which are the same
/// `Perception::step` on the same frame and tick, so the outputs do not
/// depend on the number of workers. No workers: everything on one thread.
/// `compute_clock` times each perception step (monotonic ns);
/// `progress(done_ns, total_ns)` is called as recording time advances.
pub fn replay_bag(
    reader: &BagReader,
    perception: PerceptionHalves,
    params: &Params,
    opts: &EngineOptions,
    slice: ReplaySlice,
    compute_clock: &(dyn Fn() -> u64 + Sync),
    mut progress: impl FnMut(u64, u64),
) -> Result<ReplayOutput, ReplayError> {
    check_topics(reader, opts)?;
    let PerceptionHalves {
        timeline: perception,
        workers,
    } = perception;
    let bag_start = reader.start_time_ns();
    let bag_end = reader.end_time_ns();
    let start = bag_start.saturating_add(slice.start_offset_ns);
    if start > bag_end {
        return Err(ReplayError::EmptySlice {
            bag: reader.path().display().to_string(),
            start_s: slice.start_offset_ns as f64 * 1e-9,
            duration_s: reader.duration_ns() as f64 * 1e-9,
        });
    }
    // the window is half-open; the last message of the bag is included
    let end_excl = match slice.duration_ns {
        Some(d) => start.saturating_add(d).min(bag_end.saturating_add(1)),
        None => bag_end.saturating_add(1),
    };
    let total = end_excl.saturating_sub(1).saturating_sub(start);
    let filter = MessageFilter::all()
        .with_topics(opts.topics.all())
        .with_window(start, end_excl);
    let core = params.control_core();
    let clock = || compute_clock();
    let speed = speed_from_params(params)?;
    let mut engine = ReplayEngine::new(perception, &core, speed, opts.clone(), start, clock);
    let parallel = !workers.is_empty();
    std::thread::scope(|scope| -> Result<ReplayOutput, ReplayError> {
        let (job_tx, job_rx) = mpsc::channel::<Job>();
        let (res_tx, res_rx) = mpsc::channel::<JobResult>();
        let job_rx = Arc::new(Mutex::new(job_rx));
        let capture = opts.capture_distributions;
        for mut p in workers {
            let (rx, tx) = (job_rx.clone(), res_tx.clone());
            scope.spawn(move || loop {
                let job = match rx.lock() {
                    Ok(guard) => guard.recv(),
                    Err(_) => return,
                };
                let Ok(job) = job else { return };
                let frame = Frame {
                    meta: Some(job.meta),
                    data: job.data,
                };
                let mut clock = || compute_clock();
                let r = perception_step(&mut p, &frame, job.tick_ns, capture, &mut clock);
                let Some(step) = r.step else { continue };
                let r = JobResult {
                    key: job.key,
                    tick_ns: job.tick_ns,
                    step: PrecomputedStep {
                        step,
                        distribution: r.distribution,
                        compute_ns: r.compute_ns,
                        stage_ns: r.stage_ns,
                    },
                };
                if tx.send(r).is_err() {
                    return;
                }
            });
        }
        drop(res_tx);
        let dispatched = Rc::new(RefCell::new(HashSet::new()));
        let mut planner = Planner::new(opts, &core.node, job_tx, dispatched.clone());
        if parallel {
            engine.set_oracle(Box::new(ChannelOracle {
                rx: res_rx,
                ready: HashMap::new(),
                dispatched,
            }));
        } else {
            planner.disable();
        }
        let mut buf: VecDeque<BagMessage> = VecDeque::new();
        let mut last_log = start;
        let mut n: u64 = 0;
        for msg in reader.messages(&filter) {
            let msg = msg?;
            last_log = last_log.max(msg.log_time_ns);
            planner.observe(&msg);
            buf.push_back(msg);
            while buf
                .front()
                .is_some_and(|m| m.log_time_ns.saturating_add(LOOKAHEAD_NS) < last_log || !parallel)
            {
                if let Some(m) = buf.pop_front() {
                    engine.handle_message(&m);
                    n += 1;
                    if n % 64 == 0 {
                        progress(m.log_time_ns.saturating_sub(start), total);
                    }
                }
            }
        }
        planner.flush();
        for m in buf.drain(..) {
            engine.handle_message(&m);
        }
        let end = match slice.duration_ns {
            Some(_) => end_excl.saturating_sub(1),
            None => last_log,
        };
        let out = engine.finish(end);
        drop(planner); // closes the job channel: the workers end
        progress(total, total);
        Ok(out)
    })
}

/// A camera frame identified by (log time, header stamp).
type FrameKey = (u64, u64);

struct Job {
    key: FrameKey,
    tick_ns: u64,
    meta: FrameMeta,
    data: Vec<u8>,
}

struct JobResult {
    key: FrameKey,
    tick_ns: u64,
    step: PrecomputedStep,
}

/// Predicts from the message times alone which frames the inference loop
/// will take and at which tick, with the engine's rules: a camera frame the
/// rate gate ([`FrameRateGate`]) admits is taken at its arrival instant,
/// the last of several at one instant. A frame is known to be taken once a
/// message later than its arrival was read. Frames that will be stale are
/// left to the timeline (their step costs nothing). A wrong prediction only
/// costs time: the engine computes any frame the oracle does not have, and
/// ignores unused results.
pub struct Planner {
    enabled: bool,
    camera: String,
    gate: FrameRateGate,
    max_age_ns: u64,
    /// The frame the gate admitted at the latest instant (its `tick_ns`).
    group: Option<Job>,
    jobs: mpsc::Sender<Job>,
    dispatched: Rc<RefCell<HashSet<FrameKey>>>,
}

impl Planner {
    fn new(
        opts: &EngineOptions,
        node: &crate::node::NodeParams,
        jobs: mpsc::Sender<Job>,
        dispatched: Rc<RefCell<HashSet<FrameKey>>>,
    ) -> Self {
        Self {
            enabled: true,
            camera: opts.topics.camera.clone(),
            gate: FrameRateGate::new(node.inference_period_ns()),
            max_age_ns: node.max_frame_age_ns(),
            group: None,
            jobs,
            dispatched,
        }
    }

    fn disable(&mut self) {
        self.enabled = false;
    }

    fn observe(&mut self, msg: &BagMessage) {
        if !self.enabled {
            return;
        }
        let t = msg.log_time_ns;
        if self.group.as_ref().is_some_and(|job| t > job.tick_ns) {
            self.flush();
        }
        if *msg.topic != *self.camera || !self.gate.admits(MonoTime::from_ns(t)) {
            return;
        }
        let Some((stamp_ns, kind, frame_id, data)) = camera_payload(msg) else {
            return;
        };
        let job = Job {
            key: (t, stamp_ns),
            tick_ns: t,
            // as the engine puts it into the slot (log time = ROS time)
            meta: FrameMeta {
                seq: 0,
                stamp_ns: RosTime::from_ns(stamp_ns),
                recv_ns: MonoTime::from_ns(t),
                exposure_ns: MonoTime::from_ns(stamp_ns.min(t)),
                kind,
                frame_id,
            },
            data,
        };
        self.group = Some(job);
    }

    /// Dispatches the pending frame (if it will not be stale).
    fn flush(&mut self) {
        if let Some(job) = self.group.take() {
            let tick = MonoTime::from_ns(job.tick_ns);
            self.gate.taken(tick);
            if tick.since(job.meta.exposure_ns) <= self.max_age_ns {
                self.dispatched.borrow_mut().insert(job.key);
                if self.jobs.send(job).is_err() {
                    self.enabled = false;
                }
            }
        }
    }
}

/// Header stamp, payload kind and bytes of a camera message the slot
/// accepts (the same parsing as the engine's).
fn camera_payload(msg: &BagMessage) -> Option<(u64, PayloadKind, FrameId, Vec<u8>)> {
    if *msg.ros_type == *CompressedImage::ros_type_name() {
        let img: CompressedImage = bag::decode(msg).ok()?;
        let codec = CompressedCodec::parse(&img.format)?;
        Some((
            img.header.stamp.to_ns(),
            PayloadKind::Compressed { codec },
            FrameId::new(&img.header.frame_id),
            img.data,
        ))
    } else {
        let img: Image = bag::decode(msg).ok()?;
        let encoding = RawEncoding::parse(&img.encoding)?;
        Some((
            img.header.stamp.to_ns(),
            PayloadKind::Raw {
                width: img.width,
                height: img.height,
                step: img.step,
                encoding,
            },
            FrameId::new(&img.header.frame_id),
            img.data,
        ))
    }
}

/// The worker results, handed to the engine by frame and tick.
struct ChannelOracle {
    rx: mpsc::Receiver<JobResult>,
    ready: HashMap<FrameKey, JobResult>,
    dispatched: Rc<RefCell<HashSet<FrameKey>>>,
}

impl StepOracle for ChannelOracle {
    fn take(&mut self, log_ns: u64, stamp_ns: u64, tick_ns: u64) -> Option<PrecomputedStep> {
        let key = (log_ns, stamp_ns);
        if !self.dispatched.borrow_mut().remove(&key) {
            return None;
        }
        loop {
            if let Some(r) = self.ready.remove(&key) {
                return (r.tick_ns == tick_ns).then_some(r.step);
            }
            match self.rx.recv_timeout(RESULT_TIMEOUT) {
                Ok(r) => {
                    self.ready.insert(r.key, r);
                }
                Err(_) => return None,
            }
        }
    }
}
