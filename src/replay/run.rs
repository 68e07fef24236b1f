//! A rosbag2 recording through the [`ReplayEngine`]: the file adapter.
//! Opens the model and pre-processor from the node's parameters, selects
//! the topics and the time slice, feeds the messages in log-time order and
//! reports progress in recording time.

use super::engine::{EngineOptions, ReplayEngine, ReplayOutput};
use crate::bag::{BagError, BagReader, MessageFilter};
use crate::config::Params;
use crate::model::{ModelError, SteeringModel};
use crate::node::Perception;
use crate::preprocess::Preprocessor;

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
    let pre = Preprocessor::new(&params.preprocess)
        .map_err(|e| ReplayError::Preprocess(e.to_string()))?;
    let model = SteeringModel::load(&params.model).map_err(|source| ReplayError::Model {
        path: params.model.path.display().to_string(),
        source,
    })?;
    Ok(Perception::new(pre, model, params.node.max_frame_age_ns()))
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

/// Replays `slice` of the recording through the node core, with the
/// perception half built by [`perception_from_params`] (loading the model is
/// left to the caller so that replay time can be measured without it).
/// `compute_clock` times each perception step (monotonic ns);
/// `progress(done_ns, total_ns)` is called as recording time advances.
pub fn replay_bag(
    reader: &BagReader,
    perception: Perception,
    params: &Params,
    opts: &EngineOptions,
    slice: ReplaySlice,
    compute_clock: impl FnMut() -> u64,
    mut progress: impl FnMut(u64, u64),
) -> Result<ReplayOutput, ReplayError> {
    check_topics(reader, opts)?;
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
    let mut engine = ReplayEngine::new(
        perception,
        &params.control_core(),
        opts.clone(),
        start,
        compute_clock,
    );
    let mut last_log = start;
    let mut n: u64 = 0;
    for msg in reader.messages(&filter) {
        let msg = msg?;
        last_log = last_log.max(msg.log_time_ns);
        engine.handle_message(&msg);
        n += 1;
        if n % 64 == 0 {
            progress(last_log - start, total);
        }
    }
    let end = match slice.duration_ns {
        Some(_) => end_excl.saturating_sub(1),
        None => last_log,
    };
    let out = engine.finish(end);
    progress(total, total);
    Ok(out)
}
