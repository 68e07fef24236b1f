//! The fuzz targets' bodies, one plain function per target, shared by the
//! libFuzzer binaries (`fuzz/fuzz_targets/<target>.rs`, each a one-line
//! `fuzz_target!` around its function) and by the normal test suite
//! (`tests/fuzz_seeds.rs` runs every seed and every kept crash input of
//! `fuzz/seeds/<target>/` through the same function, without libFuzzer).
//!
//! A function returns normally for any input; a panic (an `assert!` here or
//! in the code under test), an abort, a hang or an allocation of gigabytes
//! is a finding.
#![allow(dead_code)]

use std::path::Path;
use std::sync::{Mutex, OnceLock};

use e2e_steer::bag::{decode, to_can_frame, BagReader, MessageFilter};
use e2e_steer::can::candump::{format_line, parse_line, CandumpReader, LogKind};
use e2e_steer_core::camera::JpegDecoderKind;
use e2e_steer_core::can::CanFrame;
use e2e_steer_core::config::Params;
use e2e_steer_core::msgs::{
    cdr, Bool, CanFrameMsg, CompressedImage, EngageRequest, Float64, Image, PoseStamped, RosType,
};
use e2e_steer_core::pacmod::traffic::TrafficSurvey;
use e2e_steer_core::pacmod::{Codec, DbcVersion, PacmodController, PacmodParams};
use e2e_steer_core::preprocess::{PreprocessParams, Preprocessor};
use e2e_steer_core::speed::trajectory::Trajectory;
use e2e_steer_core::speed::DirectionalLookup;

/// A target's body: any input, returns normally unless it found a bug.
pub type Target = fn(&[u8]);

/// Every target, by name (the file names of `fuzz/fuzz_targets/` and the
/// folders of `fuzz/seeds/`).
pub const TARGETS: &[(&str, Target)] = &[
    ("cdr_msgs", cdr_msgs),
    ("camera_encoded", camera_encoded),
    ("camera_raw", camera_raw),
    ("candump", candump),
    ("pacmod", pacmod),
    ("bag_mcap", bag_mcap),
    ("bag_sqlite", bag_sqlite),
    ("bag_metadata", bag_metadata),
    ("params_yaml", params_yaml),
    ("trajectory_csv", trajectory_csv),
];

// ---- cdr_msgs --------------------------------------------------------------

/// CDR decoding of every message type the node subscribes to (live over
/// DDS and in replay from a bag): the same `cdr_encoding` deserialiser
/// ros2-client uses, through the core's `msgs::cdr::decode`.
pub fn cdr_msgs(data: &[u8]) {
    if let Ok(m) = cdr::decode::<CompressedImage>(data) {
        // a decoded message re-encodes (what the recorder and the HIL do)
        let _ = cdr::encode(&m);
    }
    if let Ok(m) = cdr::decode::<Image>(data) {
        let _ = cdr::encode(&m);
    }
    if let Ok(m) = cdr::decode::<PoseStamped>(data) {
        let _ = m.pose.orientation.yaw_rad();
        let _ = m.header.stamp.to_ns();
    }
    let _ = cdr::decode::<Bool>(data);
    let _ = cdr::decode::<EngageRequest>(data);
    let _ = cdr::decode::<Float64>(data);
    if let Ok(m) = cdr::decode::<CanFrameMsg>(data) {
        let _ = to_can_frame(&m);
    }
}

// ---- camera_encoded --------------------------------------------------------
fn camera_params(kind: JpegDecoderKind, jpeg_threads: usize) -> PreprocessParams {
    PreprocessParams {
        frame_width: 96,
        frame_height: 64,
        crop_top: 16,
        crop_bottom: 48,
        crop_left: 8,
        crop_right: 88,
        output_width: 40,
        output_height: 8,
        jpeg_decoder: kind,
        jpeg_threads,
    }
}

static PRE_ENCODED: Mutex<Vec<Preprocessor>> = Mutex::new(Vec::new());

/// The camera path: a JPEG or PNG payload (as `CompressedImage.data`) into
/// the pre-processor, with every JPEG decoder the node offers. A small
/// configured frame (96x64) keeps executions fast; the seeds are frames of
/// that size (`fuzz/make_seeds.py`), so the decoders get past the size check.
pub fn camera_encoded(data: &[u8]) {
    let Ok(mut pre) = PRE_ENCODED.lock() else {
        return;
    };
    if pre.is_empty() {
        for (kind, threads) in [
            (JpegDecoderKind::Turbojpeg, 1),
            (JpegDecoderKind::TurbojpegCrop, 1),
            (JpegDecoderKind::TurbojpegCrop, 2),
            (JpegDecoderKind::TurbojpegCropHalf, 1),
            (JpegDecoderKind::TurbojpegCropQuarter, 1),
            (JpegDecoderKind::Zune, 1),
        ] {
            match Preprocessor::new(&camera_params(kind, threads)) {
                Ok(p) => pre.push(p),
                Err(e) => panic!("fuzz set-up: {e}"),
            }
        }
    }
    for p in pre.iter_mut() {
        if let Ok(t) = p.process_encoded(data) {
            assert_eq!(t.len(), 3 * 40 * 8);
        }
    }
    // the format string of a CompressedImage as ROS writes it
    if let Some(p) = pre.first_mut() {
        let _ = p.process_compressed("bgr8; jpeg compressed bgr8", data);
        let _ = p.process_compressed("rgb8; png compressed rgb8", data);
    }
}

// ---- camera_raw ------------------------------------------------------------
static PRE_RAW: Mutex<Option<Preprocessor>> = Mutex::new(None);

/// The camera path for `sensor_msgs/Image`: width, height, step and
/// encoding as a message may carry them (any values) and the pixel bytes,
/// into `Preprocessor::process_raw`. Input layout: width u16 LE, height u16
/// LE, step u32 LE, encoding length u8, the encoding, then the pixels.
pub fn camera_raw(data: &[u8]) {
    if data.len() < 9 {
        return;
    }
    let width = u16::from_le_bytes([data[0], data[1]]) as usize;
    let height = u16::from_le_bytes([data[2], data[3]]) as usize;
    let step = u32::from_le_bytes([data[4], data[5], data[6], data[7]]) as usize;
    let enc_len = data[8] as usize;
    let rest = &data[9..];
    if rest.len() < enc_len {
        return;
    }
    let Ok(encoding) = std::str::from_utf8(&rest[..enc_len]) else {
        return;
    };
    let pixels = &rest[enc_len..];
    let Ok(mut slot) = PRE_RAW.lock() else { return };
    if slot.is_none() {
        // the camera_encoded geometry; the decoder settings do not matter
        let d = PreprocessParams::default();
        let params = camera_params(d.jpeg_decoder, d.jpeg_threads);
        match Preprocessor::new(&params) {
            Ok(p) => *slot = Some(p),
            Err(e) => panic!("fuzz set-up: {e}"),
        }
    }
    if let Some(p) = slot.as_mut() {
        let _ = p.process_raw(width, height, step, encoding, pixels);
    }
}

// ---- candump ---------------------------------------------------------------

/// The `candump -l` log parser (`e2e-steer can decode/check`, the HIL
/// harness's recorded traffic): a whole log through `CandumpReader`.
pub fn candump(data: &[u8]) {
    let mut reader = CandumpReader::new(data);
    for rec in reader.by_ref() {
        // what is parsed formats back and parses to the same frame
        if let LogKind::Data(frame) = rec.kind {
            if let Some(line) = format_line(rec.t_ns, &rec.iface, &frame) {
                match parse_line(&line) {
                    Ok((_, _, LogKind::Data(back))) => assert_eq!(back, frame, "{line}"),
                    other => panic!("{line} did not parse back: {other:?}"),
                }
            }
        }
    }
    let _ = reader.bad_lines;
}

// ---- pacmod ----------------------------------------------------------------

/// The PACMod 3 decoder and what consumes its reports: every frame goes
/// through `Codec::decode`, the traffic survey of `can check`, and the
/// controller (engagement state machine, intervention detector, scheduler)
/// with its transmit check. Input: records of 16 bytes: id u32 LE, flags
/// (bit 0 extended, bit 1 request engage, bit 2 steering setpoint from the
/// payload), DLC (mod 9), 8 payload bytes, time step in ms u16 LE.
pub fn pacmod(data: &[u8]) {
    let codec = Codec::new(DbcVersion::V3_4);
    let mut survey = TrafficSurvey::new(DbcVersion::V3_4);
    let mut now_ns: u64 = 1_000_000_000;
    let mut ctl = PacmodController::new(PacmodParams::default(), now_ns);
    for rec in data.chunks_exact(16) {
        let id = u32::from_le_bytes([rec[0], rec[1], rec[2], rec[3]]);
        let flags = rec[4];
        let len = rec[5] % 9;
        let mut payload = [0u8; 8];
        payload[..len as usize].copy_from_slice(&rec[6..6 + len as usize]);
        let dt_ms = u16::from_le_bytes([rec[14], rec[15]]);
        now_ns += u64::from(dt_ms) * 1_000_000;
        let frame = CanFrame {
            id: if flags & 1 != 0 {
                id & 0x1FFF_FFFF
            } else {
                id & 0x7FF
            },
            extended: flags & 1 != 0,
            len,
            data: payload,
        };
        if let Ok(msg) = codec.decode(&frame) {
            // a decoded report re-encodes to a frame of the same id
            let mut stats = Default::default();
            let back = codec.encode(&msg, &mut stats);
            assert_eq!(back.id, frame.id);
        }
        let _ = survey.add(now_ns, &frame);
        if flags & 2 != 0 {
            ctl.request_engage(now_ns);
        }
        if flags & 4 != 0 {
            let angle = f64::from(i16::from_le_bytes([payload[0], payload[1]])) / 1000.0;
            ctl.set_steering_setpoint(angle, now_ns);
        }
        let _ = ctl.handle_frame(&frame, now_ns);
        // at most one frame per frame spacing: a few polls drain it
        for _ in 0..8 {
            match ctl.poll_transmit(now_ns) {
                Some(out) => assert!(out.len <= 8),
                None => break,
            }
        }
        while ctl.poll_event().is_some() {}
        let _ = ctl.next_deadline_ns();
    }
    let _ = survey.verdict();
    let _ = ctl.counters();
}

// ---- the rosbag2 reader -------------------------------------------------

/// At most this many messages are read from one input (a fuzzed summary
/// may claim billions; the reader yields them lazily).
const MAX_MESSAGES: usize = 10_000;

/// Opens a bag, reads every summary and every message, and decodes the
/// messages the replay decodes.
fn read_all(path: &Path) {
    let Ok(bag) = BagReader::open(path) else {
        return;
    };
    let _ = (bag.topics(), bag.message_count(), bag.duration_ns());
    let _ = (bag.start_time_ns(), bag.end_time_ns(), bag.custom_data());
    for msg in bag.messages(&MessageFilter::all()).take(MAX_MESSAGES) {
        let Ok(msg) = msg else { break };
        let ty = msg.ros_type.as_ref();
        if ty == CompressedImage::ros_type_name() {
            let _ = decode::<CompressedImage>(&msg);
        } else if ty == Image::ros_type_name() {
            let _ = decode::<Image>(&msg);
        } else if ty == PoseStamped::ros_type_name() {
            let _ = decode::<PoseStamped>(&msg);
        } else if ty == CanFrameMsg::ros_type_name() {
            if let Ok(f) = decode::<CanFrameMsg>(&msg) {
                let _ = to_can_frame(&f);
            }
        }
    }
    // a time window and a topic filter take other paths through the readers
    let filter = MessageFilter::all()
        .with_topics(["/current_pose"])
        .with_window(bag.start_time_ns().saturating_add(1), bag.end_time_ns());
    for msg in bag.messages(&filter).take(MAX_MESSAGES) {
        if msg.is_err() {
            break;
        }
    }
}

// ---- bag_mcap --------------------------------------------------------------
static DIR_MCAP: OnceLock<Option<tempfile::TempDir>> = OnceLock::new();

/// The rosbag2 reader on a single mcap storage file (`BagReader::open` of
/// a `.mcap` path): summaries, every message, the replay's decoding.
pub fn bag_mcap(data: &[u8]) {
    read_all(&input_file(&DIR_MCAP, "input.mcap", data));
}

/// `data` written to `name` in a temporary directory made once per process.
fn input_file(
    dir: &'static OnceLock<Option<tempfile::TempDir>>,
    name: &str,
    data: &[u8],
) -> std::path::PathBuf {
    let Some(dir) = dir.get_or_init(|| tempfile::tempdir().ok()) else {
        panic!("fuzz set-up: no temporary directory");
    };
    let path = dir.path().join(name);
    if std::fs::write(&path, data).is_err() {
        panic!("fuzz set-up: cannot write {}", path.display());
    }
    path
}

// ---- bag_sqlite ------------------------------------------------------------
static DIR_SQLITE: OnceLock<Option<tempfile::TempDir>> = OnceLock::new();

/// The rosbag2 reader on a single sqlite storage file (`BagReader::open` of
/// a `.db3` path): summaries, every message, the replay's decoding.
pub fn bag_sqlite(data: &[u8]) {
    read_all(&input_file(&DIR_SQLITE, "input.db3", data));
}

// ---- bag_metadata ----------------------------------------------------------
const MCAP: &[u8] = include_bytes!("seeds/bag_mcap/small.mcap");
const DB3: &[u8] = include_bytes!("seeds/bag_sqlite/small.db3");

static DIR_META: OnceLock<Option<tempfile::TempDir>> = OnceLock::new();

fn make_dir() -> Option<tempfile::TempDir> {
    let dir = tempfile::tempdir().ok()?;
    std::fs::write(dir.path().join("bag_mcap_0.mcap"), MCAP).ok()?;
    std::fs::write(dir.path().join("bag_sqlite_0.db3"), DB3).ok()?;
    Some(dir)
}

/// The rosbag2 reader on a bag directory: the input is `metadata.yaml`; the
/// directory also holds small valid storage files (`bag_mcap_0.mcap`,
/// `bag_sqlite_0.db3`, the seeds of the storage targets) that a fuzzed
/// metadata file may name, so the reader gets past the file checks.
pub fn bag_metadata(data: &[u8]) {
    let Some(dir) = DIR_META.get_or_init(make_dir) else {
        panic!("fuzz set-up: cannot make the bag directory");
    };
    let meta = dir.path().join("metadata.yaml");
    if std::fs::write(&meta, data).is_err() {
        panic!("fuzz set-up: cannot write {}", meta.display());
    }
    read_all(dir.path());
}

// ---- params_yaml -----------------------------------------------------------

/// The node's parameters file (ROS 2 params YAML): parsing, validation, and
/// what the node derives from a valid one.
pub fn params_yaml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(params) = Params::from_yaml_str(text) else {
        return;
    };
    if params.validate().is_ok() {
        let _ = params.control_core();
    }
}

// ---- trajectory_csv --------------------------------------------------------

/// The expert trajectory CSV (speed control): loading and validation, then
/// what the node builds from a loaded one: the written form and the
/// directional nearest-point lookup (a k-d tree) with a query per point.
pub fn trajectory_csv(data: &[u8]) {
    let path = Path::new("fuzz.csv");
    let Ok(traj) = Trajectory::from_csv_reader(data, path, 2) else {
        return;
    };
    let mut out = Vec::new();
    if traj.write_csv(&mut out, path).is_ok() {
        // what was written loads back to the same points
        match Trajectory::from_csv_reader(out.as_slice(), path, 2) {
            Ok(back) => assert_eq!(back.len(), traj.len()),
            Err(e) => panic!("written trajectory does not load back: {e}"),
        }
    }
    let Ok(lookup) = DirectionalLookup::new(&traj, 2.0) else {
        return;
    };
    for p in traj.points().iter().take(64) {
        let _ = lookup.lookup(p.x_m, p.y_m, p.yaw_rad, 5.0);
        let _ = lookup.nearest(p.x_m + 1.0, p.y_m - 1.0, -p.yaw_rad);
    }
}
