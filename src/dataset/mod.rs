//! `e2e-steer dataset export`: rosbag2 recordings -> the training dataset
//! (`docs/dataset-format.md`), through the node's own pre-processing.
//!
//! Each camera frame goes through the same `Preprocessor` the node runs
//! (the crop, the OpenCV-exact bilinear resize), and its model input is
//! stored as uint8 NHWC RGB rows (`float32(pixel) / 255` is then exactly
//! the node's tensor). Labels are read from the same recording, aligned at
//! the frame stamp as replay aligns its ground truth (`replay::series`):
//! the human's steering-wheel angle from STEERING_RPT.MANUAL_INPUT (or a
//! `std_msgs/Float64` topic), the speed from VEHICLE_SPEED_RPT.
//!
//! A recording may describe itself in its `metadata.yaml` `custom_data`
//! under [`INFO_KEY`] (JSON, [`RecordingInfo`]): its track, style,
//! direction and split, and its camera streams, such as the displaced
//! recovery cameras of the synthetic recordings with their own labels.
//! Each stream's frames form their own sequences.

pub mod npy;

use crate::bag::{self, BagError, BagMessage, BagReader, MessageFilter};
use crate::config::Params;
use crate::msgs::{CanFrameMsg, CompressedImage, Float64, Image, RosType};
use crate::pacmod::{Codec, Message};
use crate::preprocess::{PreprocessInitError, PreprocessParams, Preprocessor};
use crate::replay::series::{Series, DEFAULT_MAX_GAP_NS};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The `custom_data` key of a recording's self-description.
pub const INFO_KEY: &str = "e2e_steer.dataset";
/// Rows per shard unless asked otherwise (220 MB).
pub const DEFAULT_SHARD_ROWS: usize = 4096;
/// Messages decoded together (in parallel).
const BATCH: usize = 64;

/// One camera stream of a recording and where its label comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraStream {
    /// `sensor_msgs/CompressedImage` or `sensor_msgs/Image`.
    pub topic: String,
    /// `std_msgs/Float64` steering-wheel angle (rad) labelling this stream;
    /// `None`: STEERING_RPT.MANUAL_INPUT (or the export's steering topic).
    #[serde(default)]
    pub label_topic: Option<String>,
    /// The camera displaced sideways from where the expert drove (m, left +).
    #[serde(default)]
    pub offset_m: Option<f64>,
    /// The camera yawed from the expert's heading (rad, left +).
    #[serde(default)]
    pub heading_rad: Option<f64>,
}

/// What a recording says about itself ([`INFO_KEY`]); every field optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordingInfo {
    #[serde(default)]
    pub track_id: Option<String>,
    #[serde(default)]
    pub style: Option<String>,
    #[serde(default)]
    pub direction: Option<String>,
    #[serde(default)]
    pub split: Option<String>,
    #[serde(default)]
    pub cameras: Vec<CameraStream>,
}

/// How to export.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// The node's pre-processing (the `preprocess:` section).
    pub preprocess: PreprocessParams,
    /// The main camera when a recording does not name its streams.
    pub camera_topic: String,
    /// PACMod reports (`can_msgs/Frame`).
    pub can_topic: String,
    /// A `std_msgs/Float64` label topic instead of STEERING_RPT (for the
    /// streams without their own).
    pub steering_topic: Option<String>,
    /// Overrides every recording's `split`.
    pub split: Option<String>,
    pub name: String,
    pub shard_rows: usize,
    /// Pre-processing threads.
    pub threads: usize,
}

impl ExportOptions {
    pub fn new(params: &Params) -> Self {
        Self {
            preprocess: params.preprocess.clone(),
            camera_topic: params.io.camera_topic.clone(),
            can_topic: crate::replay::engine::DEFAULT_CAN_TOPIC.into(),
            steering_topic: None,
            split: None,
            name: "e2e-steer-dataset".into(),
            shard_rows: DEFAULT_SHARD_ROWS,
            threads: 2,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error("pre-processing: {0}")]
    Preprocess(#[from] PreprocessInitError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{bag}: custom_data `{INFO_KEY}` is not a recording description: {reason}")]
    Info { bag: PathBuf, reason: String },
    #[error("{bag}: {reason}")]
    Recording { bag: PathBuf, reason: String },
    #[error("{0} exists; choose a new output folder")]
    OutExists(PathBuf),
    #[error("no sample was exported (no camera frame with a label and a speed)")]
    Empty,
}

/// Why frames were not exported.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Dropped {
    /// Messages that were not a decodable camera message.
    pub bad_message: u64,
    /// Unsupported format / encoding.
    pub unsupported: u64,
    /// The pre-processor refused the frame (corrupt, wrong size).
    pub decode_error: u64,
    /// No label at the frame stamp.
    pub no_label: u64,
    /// No speed at the frame stamp.
    pub no_speed: u64,
}

/// What one recording gave.
#[derive(Clone, Debug, Serialize)]
pub struct RecordingReport {
    pub name: String,
    pub frames: u64,
    pub samples: u64,
    pub sequences: u64,
    pub duration_s: f64,
    pub dropped: Dropped,
}

/// What the export did.
#[derive(Clone, Debug, Serialize)]
pub struct ExportReport {
    pub samples: u64,
    pub shards: usize,
    pub recordings: Vec<RecordingReport>,
    /// Recording time covered (s, the sum over recordings).
    pub recorded_s: f64,
}

/// The row of one exported frame.
struct Row {
    sequence: u64,
    seq_index: u64,
    stamp_ns: u64,
    steering_rad: f64,
    speed_m_s: f64,
}

#[derive(Serialize)]
struct ShardEntry {
    file: String,
    rows: usize,
}

/// The writer of the dataset directory: shards, index rows, meta.
struct Out {
    dir: PathBuf,
    shard_rows: usize,
    shard: Option<npy::NpyWriter>,
    shards: Vec<ShardEntry>,
    index: csv::Writer<std::fs::File>,
    samples: u64,
}

const IMAGE_SHAPE: [usize; 3] = [68, 264, 3];

impl Out {
    fn create(dir: &Path, shard_rows: usize) -> Result<Self, DatasetError> {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        let index_path = dir.join("index.csv");
        let mut index = csv::Writer::from_path(&index_path).map_err(|e| csv_err(&index_path, e))?;
        index
            .write_record([
                "sample",
                "shard",
                "row",
                "recording",
                "sequence",
                "seq_index",
                "stamp_ns",
                "steering_rad",
                "speed_m_s",
                "recovery_offset_m",
                "recovery_heading_rad",
            ])
            .map_err(|e| csv_err(&index_path, e))?;
        Ok(Self {
            dir: dir.into(),
            shard_rows: shard_rows.max(1),
            shard: None,
            shards: Vec::new(),
            index,
            samples: 0,
        })
    }

    fn push(
        &mut self,
        pixels: &[u8],
        row: &Row,
        recording: &str,
        stream: &CameraStream,
    ) -> Result<(), DatasetError> {
        if self
            .shard
            .as_ref()
            .is_some_and(|s| s.rows() >= self.shard_rows)
        {
            self.close_shard()?;
        }
        let shard = match &mut self.shard {
            Some(s) => s,
            None => {
                let file = format!("images-{:05}.npy", self.shards.len());
                let path = self.dir.join(&file);
                let w =
                    npy::NpyWriter::create(&path, &IMAGE_SHAPE).map_err(|e| io_err(&path, e))?;
                self.shards.push(ShardEntry { file, rows: 0 });
                self.shard.insert(w)
            }
        };
        let shard_index = self.shards.len() - 1;
        let in_shard = shard.rows();
        shard
            .push(pixels)
            .map_err(|e| io_err(&self.dir.join(&self.shards[shard_index].file), e))?;
        let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
        let index_path = self.dir.join("index.csv");
        self.index
            .write_record([
                self.samples.to_string(),
                shard_index.to_string(),
                in_shard.to_string(),
                recording.to_string(),
                row.sequence.to_string(),
                row.seq_index.to_string(),
                row.stamp_ns.to_string(),
                format!("{}", row.steering_rad),
                format!("{}", row.speed_m_s),
                opt(stream.offset_m),
                opt(stream.heading_rad),
            ])
            .map_err(|e| csv_err(&index_path, e))?;
        self.samples += 1;
        Ok(())
    }

    fn close_shard(&mut self) -> Result<(), DatasetError> {
        if let Some(s) = self.shard.take() {
            let last = self.shards.len() - 1;
            let path = self.dir.join(&self.shards[last].file);
            self.shards[last].rows = s.finish().map_err(|e| io_err(&path, e))?;
        }
        Ok(())
    }
}

fn io_err(path: &Path, source: std::io::Error) -> DatasetError {
    DatasetError::Io {
        path: path.into(),
        source,
    }
}

fn csv_err(path: &Path, e: csv::Error) -> DatasetError {
    io_err(path, std::io::Error::other(e))
}

/// The recording's self-description, if it has one.
pub fn recording_info(reader: &BagReader) -> Result<Option<RecordingInfo>, DatasetError> {
    match reader.custom_data().get(INFO_KEY) {
        None => Ok(None),
        Some(text) => serde_json::from_str(text)
            .map(Some)
            .map_err(|e| DatasetError::Info {
                bag: reader.path().into(),
                reason: e.to_string(),
            }),
    }
}

/// A bag's name: its folder (or file stem).
fn bag_name(path: &Path) -> String {
    let p = if path.is_dir() {
        path.file_name()
    } else {
        path.file_stem()
    };
    p.map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned())
}

/// Label and speed series of a recording, on the log time.
struct Labels {
    steering: Series<f64>,
    speed: Series<f64>,
    /// Per Float64 label topic.
    topics: Vec<(String, Series<f64>)>,
}

fn read_labels(
    reader: &BagReader,
    can_topic: &str,
    label_topics: &BTreeSet<String>,
) -> Result<Labels, DatasetError> {
    let codec = Codec::new(Default::default());
    let mut labels = Labels {
        steering: Series::new(),
        speed: Series::new(),
        topics: label_topics
            .iter()
            .map(|t| (t.clone(), Series::new()))
            .collect(),
    };
    let mut topics: Vec<String> = label_topics.iter().cloned().collect();
    topics.push(can_topic.into());
    for msg in reader.messages(&MessageFilter::all().with_topics(topics)) {
        let msg = msg?;
        let t = msg.log_time_ns;
        if *msg.topic == *can_topic {
            let Ok(m) = bag::decode::<CanFrameMsg>(&msg) else {
                continue;
            };
            let Ok(Some(frame)) = bag::to_can_frame(&m) else {
                continue;
            };
            match codec.decode(&frame) {
                Ok(Message::SteeringRpt(r)) => {
                    labels.steering.push(t, r.manual_input_rad);
                }
                Ok(Message::VehicleSpeedRpt(r)) if r.valid => {
                    labels.speed.push(t, r.speed_m_s);
                }
                _ => {}
            }
        } else if let Some((_, s)) = labels.topics.iter_mut().find(|(n, _)| **n == *msg.topic) {
            if let Ok(v) = bag::decode::<Float64>(&msg) {
                if v.data.is_finite() {
                    s.push(t, v.data);
                }
            }
        }
    }
    Ok(labels)
}

/// One camera message, parsed (the payload stays in the message).
struct Frame {
    stamp_ns: u64,
    kind: Option<Payload>,
}

enum Payload {
    Compressed(CompressedImage),
    Raw(Image),
}

fn parse_camera(msg: &BagMessage) -> Result<Frame, BagError> {
    if *msg.ros_type == *CompressedImage::ros_type_name() {
        let img: CompressedImage = bag::decode(msg)?;
        Ok(Frame {
            stamp_ns: img.header.stamp.to_ns(),
            kind: Some(Payload::Compressed(img)),
        })
    } else {
        let img: Image = bag::decode(msg)?;
        Ok(Frame {
            stamp_ns: img.header.stamp.to_ns(),
            kind: Some(Payload::Raw(img)),
        })
    }
}

/// The model input as uint8 NHWC RGB, from the pre-processor's NCHW
/// `pixel / 255` tensor (exact: `round(f32(k) / 255 * 255) == k`).
pub fn tensor_to_nhwc(tensor: &[f32], height: usize, width: usize, out: &mut [u8]) {
    let plane = height * width;
    for (i, px) in out.chunks_exact_mut(3).enumerate().take(plane) {
        for (c, v) in px.iter_mut().enumerate() {
            let x = tensor.get(c * plane + i).copied().unwrap_or(0.0);
            *v = (x * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
}

/// What pre-processing made of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Decoded {
    Done,
    /// A format or encoding the node does not take.
    Unsupported,
    /// The pre-processor refused it (corrupt, wrong size).
    Refused,
}

/// Pre-processes one parsed frame into `out`.
fn preprocess(pre: &mut Preprocessor, frame: &Frame, out: &mut [u8]) -> Decoded {
    let p = pre.params().clone();
    let r = match &frame.kind {
        Some(Payload::Compressed(img)) => {
            if crate::node::CompressedCodec::parse(&img.format).is_none() {
                return Decoded::Unsupported;
            }
            pre.process_compressed(&img.format, &img.data)
        }
        Some(Payload::Raw(img)) => {
            if crate::node::RawEncoding::parse(&img.encoding).is_none() {
                return Decoded::Unsupported;
            }
            pre.process_raw(
                img.width as usize,
                img.height as usize,
                img.step as usize,
                &img.encoding,
                &img.data,
            )
        }
        None => return Decoded::Unsupported,
    };
    match r {
        Ok(t) => {
            tensor_to_nhwc(t, p.output_height, p.output_width, out);
            Decoded::Done
        }
        Err(_) => Decoded::Refused,
    }
}

/// Exports `bags` into the new folder `out`. Every recording is opened and
/// checked before anything is written; on a later error the partial folder
/// is removed.
pub fn export(
    bags: &[PathBuf],
    out: &Path,
    opts: &ExportOptions,
    progress: impl FnMut(&str, u64),
) -> Result<ExportReport, DatasetError> {
    if out.exists() {
        return Err(DatasetError::OutExists(out.into()));
    }
    let mut plans = Vec::with_capacity(bags.len());
    for path in bags {
        let reader = BagReader::open(path)?;
        let (info, streams) = streams_of(&reader, opts)?;
        plans.push(Plan {
            path: path.clone(),
            reader,
            info,
            streams,
        });
    }
    let r = export_all(plans, out, opts, progress);
    if r.is_err() {
        let _ = std::fs::remove_dir_all(out);
    }
    r
}

/// The camera streams of a recording (its own description, else the main
/// camera of `opts`), each checked to be in the recording.
fn streams_of(
    reader: &BagReader,
    opts: &ExportOptions,
) -> Result<(RecordingInfo, Vec<CameraStream>), DatasetError> {
    let info = recording_info(reader)?.unwrap_or_default();
    let streams = if info.cameras.is_empty() {
        vec![CameraStream {
            topic: opts.camera_topic.clone(),
            label_topic: opts.steering_topic.clone(),
            offset_m: None,
            heading_rad: None,
        }]
    } else {
        info.cameras.clone()
    };
    for s in &streams {
        if reader.topic(&s.topic).is_none() {
            return Err(DatasetError::Recording {
                bag: reader.path().into(),
                reason: format!("no camera topic {}", s.topic),
            });
        }
    }
    Ok((info, streams))
}

/// One recording, opened and checked.
struct Plan {
    path: PathBuf,
    reader: BagReader,
    info: RecordingInfo,
    streams: Vec<CameraStream>,
}

fn export_all(
    plans: Vec<Plan>,
    out: &Path,
    opts: &ExportOptions,
    mut progress: impl FnMut(&str, u64),
) -> Result<ExportReport, DatasetError> {
    let p = &opts.preprocess;
    if (p.output_height, p.output_width) != (IMAGE_SHAPE[0], IMAGE_SHAPE[1]) {
        return Err(DatasetError::Recording {
            bag: PathBuf::new(),
            reason: format!(
                "the dataset format holds 264x68 images; preprocess.output is {}x{}",
                p.output_width, p.output_height
            ),
        });
    }
    let threads = opts.threads.clamp(1, 16);
    let mut pres = (0..threads)
        .map(|_| crate::workers::preprocessor(p))
        .collect::<Result<Vec<_>, _>>()?;
    let mut w = Out::create(out, opts.shard_rows)?;
    let mut recordings = Vec::new();
    let mut meta_recordings = Vec::new();
    let mut names = BTreeSet::new();
    let mut next_sequence = 0u64;
    let row_len: usize = IMAGE_SHAPE.iter().product();
    let mut pixels = vec![0u8; row_len * BATCH];
    for (r_index, plan) in plans.into_iter().enumerate() {
        let Plan {
            path,
            reader,
            info,
            streams,
        } = plan;
        let mut name = bag_name(&path);
        while !names.insert(name.clone()) {
            name = format!("{name}-{r_index}");
        }
        let label_topics: BTreeSet<String> = streams
            .iter()
            .filter_map(|s| {
                s.label_topic
                    .clone()
                    .or_else(|| opts.steering_topic.clone())
            })
            .collect();
        let labels = read_labels(&reader, &opts.can_topic, &label_topics)?;
        let mut rep = RecordingReport {
            name: name.clone(),
            frames: 0,
            samples: 0,
            sequences: 0,
            duration_s: reader.duration_ns() as f64 * 1e-9,
            dropped: Dropped::default(),
        };
        let mut periods = Vec::new();
        for stream in &streams {
            let label = stream
                .label_topic
                .as_ref()
                .or(opts.steering_topic.as_ref())
                .and_then(|t| labels.topics.iter().find(|(n, _)| n == t))
                .map_or(&labels.steering, |(_, s)| s);
            let mut seq: Option<(u64, u64, u64)> = None; // (sequence, next index, last stamp)
            let mut gap = StampGap::default();
            let filter = MessageFilter::all().with_topics([stream.topic.clone()]);
            let mut iter = reader.messages(&filter);
            loop {
                let mut batch = Vec::with_capacity(BATCH);
                for msg in iter.by_ref() {
                    batch.push(msg?);
                    if batch.len() == BATCH {
                        break;
                    }
                }
                if batch.is_empty() {
                    break;
                }
                let frames: Vec<Result<Frame, BagError>> = batch.iter().map(parse_camera).collect();
                let results = decode_batch(&mut pres, &frames, &mut pixels, row_len);
                for (k, (frame, result)) in frames.iter().zip(&results).enumerate() {
                    rep.frames += 1;
                    let frame = match frame {
                        Ok(f) => f,
                        Err(_) => {
                            rep.dropped.bad_message += 1;
                            seq = None;
                            continue;
                        }
                    };
                    let new_run = gap.breaks(frame.stamp_ns);
                    let ok = match result {
                        Decoded::Done => true,
                        Decoded::Unsupported => {
                            rep.dropped.unsupported += 1;
                            false
                        }
                        Decoded::Refused => {
                            rep.dropped.decode_error += 1;
                            false
                        }
                    };
                    let steering = label.interpolate(frame.stamp_ns, DEFAULT_MAX_GAP_NS);
                    let speed = labels.speed.interpolate(frame.stamp_ns, DEFAULT_MAX_GAP_NS);
                    let (Some(steering_rad), Some(speed_m_s), true) = (steering, speed, ok) else {
                        if ok {
                            if steering.is_none() {
                                rep.dropped.no_label += 1;
                            } else {
                                rep.dropped.no_speed += 1;
                            }
                        }
                        seq = None;
                        continue;
                    };
                    let (sequence, seq_index) = match seq {
                        Some((s, i, last)) if !new_run && frame.stamp_ns > last => (s, i),
                        _ => {
                            next_sequence += 1;
                            rep.sequences += 1;
                            (next_sequence - 1, 0)
                        }
                    };
                    seq = Some((sequence, seq_index + 1, frame.stamp_ns));
                    let row = Row {
                        sequence,
                        seq_index,
                        stamp_ns: frame.stamp_ns,
                        steering_rad,
                        speed_m_s,
                    };
                    w.push(&pixels[k * row_len..(k + 1) * row_len], &row, &name, stream)?;
                    rep.samples += 1;
                }
                progress(&name, rep.frames);
            }
            periods.extend(gap.period_ns());
        }
        let frame_period_ns = periods.first().copied();
        meta_recordings.push(serde_json::json!({
            "name": name,
            "source": path.file_name().map(|s| s.to_string_lossy().into_owned()),
            "track_id": info.track_id,
            "style": info.style,
            "direction": info.direction,
            "split": opts.split.clone().or(info.split.clone()),
            "frame_period_ns": frame_period_ns,
            "cameras": streams.len(),
        }));
        recordings.push(rep);
    }
    w.close_shard()?;
    w.index
        .flush()
        .map_err(|e| io_err(&w.dir.join("index.csv"), e))?;
    if w.samples == 0 {
        return Err(DatasetError::Empty);
    }
    // a recording without samples cannot be listed (the format requires one)
    let kept: Vec<serde_json::Value> = meta_recordings
        .into_iter()
        .zip(&recordings)
        .filter(|(_, r)| r.samples > 0)
        .map(|(m, _)| m)
        .collect();
    let meta = serde_json::json!({
        "format": "e2e-steer-dataset",
        "version": 1,
        "name": opts.name,
        "created_by": format!("e2e-steer dataset export {}", env!("CARGO_PKG_VERSION")),
        "image": {"height": 68, "width": 264, "channels": 3, "layout": "NHWC",
                  "dtype": "uint8", "colour": "RGB", "normalise": "divide by 255"},
        "preprocess": {
            "source_width": p.frame_width, "source_height": p.frame_height,
            "crop_top": p.crop_top, "crop_bottom": p.crop_bottom,
            "crop_left": p.crop_left, "crop_right": p.crop_right,
            "resize": "bilinear, OpenCV INTER_LINEAR semantics",
            "jpeg_decoder": p.jpeg_decoder.name(),
        },
        "label": {"column": "steering_rad", "quantity": "steering-wheel angle at the frame stamp",
                  "unit": "rad", "positive": "left",
                  "source": opts.steering_topic.as_deref().map_or("PACMod STEERING_RPT.MANUAL_INPUT (or a stream's label topic)".to_string(), |t| format!("std_msgs/Float64 {t}"))},
        "samples": w.samples,
        "shards": w.shards,
        "recordings": kept,
    });
    let meta_path = w.dir.join("meta.json");
    let mut f = std::fs::File::create(&meta_path).map_err(|e| io_err(&meta_path, e))?;
    serde_json::to_writer_pretty(&mut f, &meta)
        .map_err(|e| io_err(&meta_path, std::io::Error::other(e)))?;
    writeln!(f).map_err(|e| io_err(&meta_path, e))?;
    Ok(ExportReport {
        samples: w.samples,
        shards: w.shards.len(),
        recorded_s: recordings.iter().map(|r| r.duration_s).sum(),
        recordings,
    })
}

/// Decodes a batch on the pre-processors' threads; frame `k` lands in
/// `pixels[k * row_len..]`.
fn decode_batch(
    pres: &mut [Preprocessor],
    frames: &[Result<Frame, BagError>],
    pixels: &mut [u8],
    row_len: usize,
) -> Vec<Decoded> {
    let n = pres.len();
    let mut results = vec![Decoded::Unsupported; frames.len()];
    let rows: Vec<&mut [u8]> = pixels.chunks_mut(row_len).take(frames.len()).collect();
    // frame k goes to pre-processor k % n
    type Item<'a> = (usize, &'a mut [u8], &'a mut Decoded);
    let mut work: Vec<Vec<Item<'_>>> = (0..n).map(|_| Vec::new()).collect();
    for (k, (row, res)) in rows.into_iter().zip(results.iter_mut()).enumerate() {
        work[k % n].push((k, row, res));
    }
    std::thread::scope(|s| {
        for (pre, items) in pres.iter_mut().zip(work) {
            s.spawn(move || {
                for (k, row, res) in items {
                    if let Some(Ok(frame)) = frames.get(k) {
                        *res = preprocess(pre, frame, row);
                    }
                }
            });
        }
    });
    results
}

/// Detects frames missing from a camera stream: a stamp gap over 1.5
/// nominal periods (the median of the first gaps) starts a new sequence.
#[derive(Default)]
struct StampGap {
    last: Option<u64>,
    gaps: Vec<u64>,
    period: Option<u64>,
}

impl StampGap {
    const LEARN: usize = 31;

    fn breaks(&mut self, stamp_ns: u64) -> bool {
        let Some(last) = self.last.replace(stamp_ns) else {
            return false;
        };
        let d = stamp_ns.saturating_sub(last);
        if self.period.is_none() {
            self.gaps.push(d);
            if self.gaps.len() == Self::LEARN {
                let mut g = self.gaps.clone();
                g.sort_unstable();
                self.period = Some(g[g.len() / 2]);
            }
        }
        let period = self.period.unwrap_or_else(|| {
            let mut g = self.gaps.clone();
            g.sort_unstable();
            g[g.len() / 2]
        });
        d == 0 || d > period + period / 2
    }

    fn period_ns(&self) -> Option<u64> {
        self.period.or_else(|| {
            let mut g = self.gaps.clone();
            g.sort_unstable();
            g.get(g.len() / 2).copied()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_uint8_round_trip_through_the_tensor_is_exact() {
        for k in 0u16..=255 {
            let f = f32::from(k as u8) / 255.0;
            let mut out = [0u8; 3];
            tensor_to_nhwc(&[f, f, f], 1, 1, &mut out);
            assert_eq!(out, [k as u8; 3], "{k}");
        }
        // NCHW planes -> interleaved pixels
        let t = [0.0, 1.0, 2.0 / 255.0, 3.0 / 255.0, 4.0 / 255.0, 5.0 / 255.0];
        let mut out = [0u8; 6];
        tensor_to_nhwc(&t, 1, 2, &mut out);
        assert_eq!(out, [0, 2, 4, 255, 3, 5]);
    }

    #[test]
    fn a_missing_frame_breaks_the_run() {
        let mut g = StampGap::default();
        let p = 33_333_333u64;
        let mut breaks = Vec::new();
        for i in 0..100u64 {
            let t = if i < 50 { i * p } else { (i + 1) * p };
            breaks.push(g.breaks(t));
        }
        assert_eq!(breaks.iter().filter(|b| **b).count(), 1);
        assert!(breaks[50]);
        assert_eq!(g.period_ns(), Some(p));
    }
}
