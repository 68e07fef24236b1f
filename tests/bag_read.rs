//! Reads rosbag2 bags written by the PyPI `rosbags` package
//! (`tools/write_bag.py`, from a spec built here) and compares every value
//! with what the test asked for and the writer reports it serialized. Needs
//! Python with `rosbags`: set E2E_STEER_PYTHON (e.g. the repository's
//! `.venv/bin/python`, from scripts/setup-venv.sh).
//!
//! The same message series goes into several bags: MCAP with uncompressed,
//! zstd and lz4 chunks (closed every 64 KiB, so the small bags have many
//! chunks), sqlite3, and split bags (two files, MCAP and sqlite3). Messages
//! are written in receive order (log time plus jitter), so log times are not
//! monotonic in the file and chunk time ranges overlap, as in real
//! recordings; in the split bags one message arrives late, after the split,
//! so the parts overlap in log time and a reader must merge them.

mod bag_common;

use bag_common::{hex, unhex, write_bag, ReportBag, Rng};
use e2e_steer::bag::{self, BagError, BagMessage, BagReader, MessageFilter, StorageId};
use e2e_steer::msgs::{CanFrameMsg, CompressedImage, Float64, Image, PoseStamped};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const T0_NS: u64 = 1_700_000_000_000_000_000 + 123_456_789;
const CAMERA_JPEG: &str = "/camera/image_raw/compressed";

const TOPICS: [(&str, &str); 5] = [
    (CAMERA_JPEG, "sensor_msgs/msg/CompressedImage"),
    ("/camera/image_raw", "sensor_msgs/msg/Image"),
    ("/pose", "geometry_msgs/msg/PoseStamped"),
    ("/pacmod/can_tx", "can_msgs/msg/Frame"),
    ("/steering_angle", "std_msgs/msg/Float64"),
];

struct Expected {
    topics: BTreeMap<String, String>,
    messages: Vec<Written>,
    bags: BTreeMap<String, ReportBag>,
}

#[derive(Debug, Clone)]
struct Written {
    topic: String,
    ros_type: String,
    log_time_ns: u64,
    write_index: usize,
    /// The CDR bytes the writer serialized, hex.
    cdr: String,
    /// The decoded fields the reader must give back.
    fields: Value,
}

struct Fixture {
    _dir: tempfile::TempDir,
    root: PathBuf,
    expected: Expected,
}

/// One message to write: its spec entry and the fields the reader must decode.
struct Planned {
    topic: &'static str,
    log_ns: u64,
    spec: Value,
    fields: Value,
}

fn planned(topic: &'static str, log_ns: u64, spec: Value, fields: Value) -> Planned {
    let mut entry = json!({"topic": topic, "log_ns": log_ns});
    entry
        .as_object_mut()
        .unwrap()
        .extend(spec.as_object().unwrap().clone());
    Planned {
        topic,
        log_ns,
        spec: entry,
        fields,
    }
}

fn header(stamp_ns: u64, frame_id: &str) -> Value {
    json!({"stamp": {"sec": stamp_ns / 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000},
           "frame_id": frame_id})
}

/// The message series, in receive (write) order.
fn make_series(rng: &mut Rng) -> Vec<Planned> {
    let mut out = Vec::new();
    let duration_ns = 2_000_000_000;
    // 30 Hz JPEG-like compressed frames (random bytes between SOI and EOI markers).
    for i in 0..60 {
        let stamp = T0_NS + i * 33_333_333;
        let log = stamp + 4_000_000 + rng.range(0, 3_000_000);
        let len = rng.range(2_000, 9_000) as usize;
        let data = [
            &[0xff, 0xd8, 0xff, 0xe0][..],
            &rng.bytes(len),
            &[0xff, 0xd9],
        ]
        .concat();
        out.push(planned(
            CAMERA_JPEG,
            log,
            json!({"stamp_ns": stamp, "frame_id": "camera", "format": "jpeg", "hex": hex(&data)}),
            json!({"header": header(stamp, "camera"), "format": "jpeg", "data": hex(&data)}),
        ));
    }
    // 10 Hz raw rgb8 frames, 40x30 with 8 bytes of row padding (step 128).
    let (width, height, step) = (40, 30, 40 * 3 + 8);
    for i in 0..20 {
        let stamp = T0_NS + i * 100_000_000 + 1_000_000;
        let data = rng.bytes(step * height);
        out.push(planned(
            "/camera/image_raw",
            stamp + 6_000_000,
            json!({"stamp_ns": stamp, "frame_id": "camera", "width": width, "height": height,
                   "encoding": "rgb8", "step": step, "hex": hex(&data)}),
            json!({"header": header(stamp, "camera"), "height": height, "width": width,
                   "encoding": "rgb8", "is_bigendian": 0, "step": step, "data": hex(&data)}),
        ));
    }
    // 50 Hz poses, the quaternion given (so its bits are known here).
    for i in 0..100 {
        let stamp = T0_NS + i * 20_000_000;
        let log = stamp + rng.range(0, 2_000_000);
        let p = [
            rng.uniform(-500.0, 500.0),
            rng.uniform(-500.0, 500.0),
            rng.uniform(-5.0, 5.0),
        ];
        let yaw = rng.uniform(-3.1, 3.1);
        let q = [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()];
        out.push(planned(
            "/pose",
            log,
            json!({"stamp_ns": stamp, "frame_id": "map", "x": p[0], "y": p[1], "z": p[2],
                   "orientation": q}),
            json!({"header": header(stamp, "map"),
                   "position_bits": p.map(f64::to_bits), "orientation_bits": q.map(f64::to_bits)}),
        ));
    }
    // 100 Hz raw CAN frames from PACMod: standard ids, one extended id, short dlc.
    let ids = [
        (0x22C, false),
        (0x221, false),
        (0x18FE_F100, true),
        (0x12C, false),
    ];
    for i in 0..200u64 {
        let stamp = T0_NS + i * 10_000_000;
        let log = stamp + rng.range(0, 500_000);
        let (id, ext) = ids[i as usize % ids.len()];
        let dlc = if i % 5 == 0 { 3 } else { 8 };
        let payload: Vec<u8> = (0..8)
            .map(|k| if k < dlc { rng.next_u64() as u8 } else { 0 })
            .collect();
        out.push(planned(
            "/pacmod/can_tx",
            log,
            json!({"stamp_ns": stamp, "frame_id": "pacmod", "id": id, "extended": ext,
                   "dlc": dlc, "data": payload}),
            json!({"header": header(stamp, "pacmod"), "id": id, "is_rtr": false,
                   "is_extended": ext, "is_error": false, "dlc": dlc, "data": payload}),
        ));
    }
    // 50 Hz steering-wheel angle; two messages share a log time with a pose
    // on purpose (ties are ordered by write order).
    let pose_logs: Vec<u64> = out
        .iter()
        .filter(|m| m.topic == "/pose")
        .map(|m| m.log_ns)
        .collect();
    for i in 0..100 {
        let log = match i {
            10 | 50 => pose_logs[i as usize],
            _ => T0_NS + i * 20_000_000 + 250_000,
        };
        let value = rng.uniform(-8.0, 8.0);
        out.push(planned(
            "/steering_angle",
            log,
            json!({"data": value}),
            json!({"data_bits": value.to_bits()}),
        ));
    }
    // Receive order: log time plus jitter; the bag gets them in this order.
    let mut keyed: Vec<(u64, usize, Planned)> = out
        .into_iter()
        .enumerate()
        .map(|(k, m)| (m.log_ns + rng.range(0, 8_000_000), k, m))
        .collect();
    keyed.sort_by_key(|e| (e.0, e.1));
    let series: Vec<Planned> = keyed.into_iter().map(|e| e.2).collect();
    assert!(series.iter().map(|m| m.log_ns).max().unwrap() - T0_NS < duration_ns + 50_000_000);
    series
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path().join("bags");
        let mut series = make_series(&mut Rng::new(20261201));
        // The split bags: the first half in file 0, the rest in file 1, and one
        // camera frame of the first half arrives late, at the start of file 1.
        let half = series.len() / 2;
        let late = (0..half - 20)
            .rev()
            .find(|&i| series[i].topic == CAMERA_JPEG)
            .expect("a late frame");
        for (i, m) in series.iter_mut().enumerate() {
            let part = u8::from(i >= half || i == late);
            m.spec["part"] = json!(part);
        }
        let spec = json!({
            "typestore": "jazzy",
            "version": 9,
            "chunk_bytes": 64 * 1024,
            // the camera with a sensor-data QoS profile, as recorded from a driver
            "topics": TOPICS.map(|(name, ty)| if name == CAMERA_JPEG {
                json!({"name": name, "type": ty,
                       "qos": [{"history": "keep_last", "depth": 5, "reliability": "best_effort"}]})
            } else {
                json!({"name": name, "type": ty})
            }),
            "messages": series.iter().map(|m| &m.spec).collect::<Vec<_>>(),
            "bags": {
                "mcap_plain": {"storage": "mcap"},
                "mcap_zstd": {"storage": "mcap", "compression": "zstd"},
                "mcap_lz4": {"storage": "mcap", "compression": "lz4"},
                "sqlite3": {"storage": "sqlite3"},
                "split_mcap": {"storage": "mcap", "split": true},
                "split_sqlite3": {"storage": "sqlite3", "split": true},
            },
        });
        let report = write_bag(&spec, &root);
        assert_eq!(report.messages.len(), series.len());
        let messages: Vec<Written> = series
            .iter()
            .zip(report.messages)
            .enumerate()
            .map(|(k, (m, r))| {
                assert_eq!((r.topic.as_str(), r.log_ns), (m.topic, m.log_ns), "#{k}");
                Written {
                    topic: r.topic,
                    ros_type: r.ros_type,
                    log_time_ns: r.log_ns,
                    write_index: k,
                    cdr: r.cdr,
                    fields: m.fields.clone(),
                }
            })
            .collect();
        let topics = TOPICS
            .iter()
            .map(|(n, t)| (n.to_string(), t.to_string()))
            .collect();
        Fixture {
            _dir: dir,
            root,
            expected: Expected {
                topics,
                messages,
                bags: report.bags,
            },
        }
    })
}

const BAGS: [&str; 6] = [
    "mcap_plain",
    "mcap_zstd",
    "mcap_lz4",
    "sqlite3",
    "split_mcap",
    "split_sqlite3",
];

/// The written messages in the order a time-ordered reader must yield them:
/// by log time, ties in write order (= file order, files in order).
fn in_log_time_order(msgs: &[Written]) -> Vec<Written> {
    let mut v = msgs.to_vec();
    v.sort_by_key(|m| (m.log_time_ns, m.write_index));
    v
}

fn read_all(reader: &BagReader, filter: &MessageFilter) -> Vec<BagMessage> {
    reader
        .messages(filter)
        .collect::<Result<Vec<_>, _>>()
        .unwrap_or_else(|e| panic!("{e}"))
}

fn assert_same_series(bag: &str, got: &[BagMessage], want: &[Written]) {
    assert_eq!(got.len(), want.len(), "{bag}: message count");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert_eq!(
            (&*g.topic, g.log_time_ns),
            (w.topic.as_str(), w.log_time_ns),
            "{bag}: message {k} (written as #{})",
            w.write_index
        );
        assert_eq!(&*g.ros_type, w.ros_type, "{bag}: message {k} type");
        assert!(
            g.data == unhex(&w.cdr),
            "{bag}: message {k} ({}) payload differs",
            w.topic
        );
    }
}

fn u64_at(v: &serde_json::Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} in {v}"))
}

fn check_header(h: &e2e_steer::msgs::Header, want: &serde_json::Value) {
    assert_eq!(
        i64::from(h.stamp.sec),
        want["stamp"]["sec"].as_i64().expect("sec")
    );
    assert_eq!(
        u64::from(h.stamp.nanosec),
        u64_at(&want["stamp"], "nanosec")
    );
    assert_eq!(h.frame_id, want["frame_id"].as_str().expect("frame_id"));
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|b| f64::from_bits(b.as_u64().expect("bits")))
        .collect()
}

/// Decodes one message with the crate's types and compares every field.
fn check_decoded(g: &BagMessage, w: &Written) {
    let f = &w.fields;
    match w.ros_type.as_str() {
        "sensor_msgs/msg/CompressedImage" => {
            let m: CompressedImage = bag::decode(g).expect("CompressedImage");
            check_header(&m.header, &f["header"]);
            assert_eq!(m.format, f["format"].as_str().expect("format"));
            assert_eq!(m.data, unhex(f["data"].as_str().expect("data")));
            assert_eq!(&m.data[..2], &[0xff, 0xd8]);
        }
        "sensor_msgs/msg/Image" => {
            let m: Image = bag::decode(g).expect("Image");
            check_header(&m.header, &f["header"]);
            assert_eq!(u64::from(m.height), u64_at(f, "height"));
            assert_eq!(u64::from(m.width), u64_at(f, "width"));
            assert_eq!(u64::from(m.step), u64_at(f, "step"));
            assert!(m.step > m.width * 3, "row padding kept");
            assert_eq!(m.encoding, "rgb8");
            assert_eq!(u64::from(m.is_bigendian), u64_at(f, "is_bigendian"));
            assert_eq!(m.data, unhex(f["data"].as_str().expect("data")));
            assert_eq!(m.data.len(), (m.step * m.height) as usize);
        }
        "geometry_msgs/msg/PoseStamped" => {
            let m: PoseStamped = bag::decode(g).expect("PoseStamped");
            check_header(&m.header, &f["header"]);
            let p = m.pose.position;
            let q = m.pose.orientation;
            assert_eq!(vec![p.x, p.y, p.z], f64s(&f["position_bits"]));
            assert_eq!(vec![q.x, q.y, q.z, q.w], f64s(&f["orientation_bits"]));
        }
        "can_msgs/msg/Frame" => {
            let m: CanFrameMsg = bag::decode(g).expect("Frame");
            check_header(&m.header, &f["header"]);
            assert_eq!(u64::from(m.id), u64_at(f, "id"));
            assert_eq!(m.is_extended, f["is_extended"].as_bool().expect("ext"));
            assert_eq!(m.is_rtr, f["is_rtr"].as_bool().expect("rtr"));
            assert_eq!(m.is_error, f["is_error"].as_bool().expect("err"));
            assert_eq!(u64::from(m.dlc), u64_at(f, "dlc"));
            let data: Vec<u8> = f["data"]
                .as_array()
                .expect("data")
                .iter()
                .map(|b| b.as_u64().expect("byte") as u8)
                .collect();
            assert_eq!(m.data.to_vec(), data);
            let frame = bag::to_can_frame(&m).expect("frame").expect("data frame");
            assert_eq!(
                (frame.id, frame.extended, frame.len),
                (m.id, m.is_extended, m.dlc)
            );
            assert_eq!(frame.payload(), &data[..usize::from(m.dlc)]);
        }
        "std_msgs/msg/Float64" => {
            let m: Float64 = bag::decode(g).expect("Float64");
            assert_eq!(m.data.to_bits(), u64_at(f, "data_bits"));
        }
        other => panic!("unexpected type {other}"),
    }
}

#[test]
fn every_bag_yields_every_written_message_in_log_time_order_with_its_values() {
    let fx = fixture();
    let want = in_log_time_order(&fx.expected.messages);
    // The script writes in receive order, so the file order is not the log-time order.
    assert!(fx
        .expected
        .messages
        .windows(2)
        .any(|w| w[1].log_time_ns < w[0].log_time_ns));
    for name in BAGS {
        let info = &fx.expected.bags[name];
        let reader = BagReader::open(fx.root.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let storage = if info.storage == "mcap" {
            StorageId::Mcap
        } else {
            StorageId::Sqlite3
        };
        assert_eq!(reader.storage(), storage, "{name}");
        assert_eq!(reader.file_count(), info.files.len(), "{name}");
        let got = read_all(&reader, &MessageFilter::all());
        assert_same_series(name, &got, &want);
        for (g, w) in got.iter().zip(&want) {
            check_decoded(g, w);
        }
        assert_eq!(reader.start_time_ns(), want[0].log_time_ns, "{name}");
        assert_eq!(
            reader.end_time_ns(),
            want[want.len() - 1].log_time_ns,
            "{name}"
        );
        assert_eq!(
            reader.duration_ns(),
            reader.end_time_ns() - reader.start_time_ns()
        );
        assert_eq!(reader.message_count(), want.len() as u64, "{name}");
        assert_eq!(reader.topics().len(), fx.expected.topics.len(), "{name}");
        for t in reader.topics() {
            assert_eq!(fx.expected.topics[&t.name], t.ros_type, "{name} {}", t.name);
            assert_eq!(t.serialization_format, "cdr");
            let n = want.iter().filter(|m| m.topic == t.name).count() as u64;
            assert_eq!(t.message_count, n, "{name} {}", t.name);
        }
    }
}

#[test]
fn compressed_bags_really_use_their_chunk_compression() {
    let fx = fixture();
    for (name, codec) in [
        ("mcap_zstd", "zstd"),
        ("mcap_lz4", "lz4"),
        ("mcap_plain", ""),
    ] {
        assert_eq!(fx.expected.bags[name].compression, codec);
        let bytes = std::fs::read(fx.root.join(name).join(format!("{name}.mcap"))).expect("read");
        let summary = mcap::Summary::read(&bytes)
            .expect("summary")
            .expect("has summary");
        assert!(summary.chunk_indexes.len() > 5, "{name}: several chunks");
        assert!(
            summary.chunk_indexes.iter().all(|c| c.compression == codec),
            "{name}"
        );
        // Chunks overlap in time (receive-order writes), so the reader must merge within a file.
        let overlapping = summary
            .chunk_indexes
            .windows(2)
            .any(|w| w[1].message_start_time < w[0].message_end_time);
        assert!(
            overlapping,
            "{name}: expected overlapping chunk time ranges"
        );
    }
}

#[test]
fn split_bags_have_two_files_each_with_its_own_messages() {
    let fx = fixture();
    for name in ["split_mcap", "split_sqlite3"] {
        let info = &fx.expected.bags[name];
        assert_eq!(info.files.len(), 2);
        for (file, idx) in info.files.iter().zip(&info.file_messages) {
            let path = fx.root.join(name).join(file);
            let reader = BagReader::open(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
            let part: Vec<Written> = idx
                .iter()
                .map(|&i| fx.expected.messages[i].clone())
                .collect();
            let got = read_all(&reader, &MessageFilter::all());
            assert_same_series(file, &got, &in_log_time_order(&part));
            let n: u64 = reader.topics().iter().map(|t| t.message_count).sum();
            assert_eq!(n, part.len() as u64, "{file}: counts from storage");
        }
        // The parts overlap in log time around the split, so the merge matters.
        let last0 = info.file_messages[0]
            .iter()
            .map(|&i| fx.expected.messages[i].log_time_ns)
            .max();
        let first1 = info.file_messages[1]
            .iter()
            .map(|&i| fx.expected.messages[i].log_time_ns)
            .min();
        assert!(first1 < last0, "{name}: parts should overlap in time");
    }
}

#[test]
fn topic_filter_and_time_window() {
    let fx = fixture();
    let all = in_log_time_order(&fx.expected.messages);
    let topics = ["/pose", "/pacmod/can_tx"];
    // Window from a message's log time (included) to another's (excluded),
    // across the split point.
    let (t0, t1) = (all[100].log_time_ns, all[400].log_time_ns);
    for name in BAGS {
        let reader = BagReader::open(fx.root.join(name)).expect("open");
        let got = read_all(&reader, &MessageFilter::all().with_topics(topics));
        let want: Vec<Written> = all
            .iter()
            .filter(|m| topics.contains(&m.topic.as_str()))
            .cloned()
            .collect();
        assert_same_series(name, &got, &want);

        let got = read_all(&reader, &MessageFilter::all().with_window(t0, t1));
        let want: Vec<Written> = all
            .iter()
            .filter(|m| m.log_time_ns >= t0 && m.log_time_ns < t1)
            .cloned()
            .collect();
        assert_eq!(got[0].log_time_ns, t0, "{name}: start is inclusive");
        assert!(
            got.iter().all(|m| m.log_time_ns < t1),
            "{name}: end is exclusive"
        );
        assert_same_series(name, &got, &want);

        let filter = MessageFilter::all()
            .with_topics(["/camera/image_raw/compressed"])
            .with_window(t0, t1);
        let got = read_all(&reader, &filter);
        let want: Vec<Written> = all
            .iter()
            .filter(|m| {
                m.topic == "/camera/image_raw/compressed"
                    && m.log_time_ns >= t0
                    && m.log_time_ns < t1
            })
            .cloned()
            .collect();
        assert!(!want.is_empty());
        assert_same_series(name, &got, &want);

        assert!(
            read_all(&reader, &MessageFilter::all().with_topics(["/nope"])).is_empty(),
            "{name}"
        );
        assert!(
            read_all(&reader, &MessageFilter::all().with_window(t1, t0)).is_empty(),
            "{name}"
        );
        let after = reader.end_time_ns() + 1;
        assert!(read_all(&reader, &MessageFilter::all().with_window(after, u64::MAX)).is_empty());
    }
}

#[test]
fn single_storage_files_open_without_metadata() {
    let fx = fixture();
    let want = in_log_time_order(&fx.expected.messages);
    for (name, file) in [("mcap_zstd", "mcap_zstd.mcap"), ("sqlite3", "sqlite3.db3")] {
        let reader = BagReader::open(fx.root.join(name).join(file)).expect("open");
        assert_same_series(file, &read_all(&reader, &MessageFilter::all()), &want);
        for t in reader.topics() {
            assert_eq!(fx.expected.topics[&t.name], t.ros_type);
            let n = want.iter().filter(|m| m.topic == t.name).count() as u64;
            assert_eq!(t.message_count, n, "{file} {}", t.name);
        }
    }
    // Storage found from the first bytes when the extension says nothing.
    let dir = tempfile::tempdir().expect("tempdir");
    let copy = dir.path().join("recording");
    std::fs::copy(fx.root.join("sqlite3/sqlite3.db3"), &copy).expect("copy");
    assert_eq!(
        BagReader::open(&copy).expect("open").storage(),
        StorageId::Sqlite3
    );
}

#[test]
fn mcap_without_chunk_index_is_streamed_in_file_order() {
    // Re-write the rosbags MCAP without chunks (so without a chunk index),
    // with the mcap crate's writer, in the original file order.
    let fx = fixture();
    let src = std::fs::read(fx.root.join("mcap_plain/mcap_plain.mcap")).expect("read");
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("unchunked.mcap");
    {
        let out = std::io::BufWriter::new(std::fs::File::create(&path).expect("create"));
        let mut w = mcap::WriteOptions::new()
            .use_chunks(false)
            .create(out)
            .expect("writer");
        for m in mcap::MessageStream::new(&src).expect("stream") {
            w.write(&m.expect("message")).expect("write");
        }
        w.finish().expect("finish");
    }
    let reader = BagReader::open(&path).expect("open");
    let mut file_order = fx.expected.messages.clone();
    file_order.sort_by_key(|m| m.write_index);
    assert_same_series(
        "unchunked",
        &read_all(&reader, &MessageFilter::all()),
        &file_order,
    );
    let only_pose: Vec<Written> = file_order
        .iter()
        .filter(|m| m.topic == "/pose")
        .cloned()
        .collect();
    assert_same_series(
        "unchunked",
        &read_all(&reader, &MessageFilter::all().with_topics(["/pose"])),
        &only_pose,
    );
    assert_eq!(reader.message_count(), file_order.len() as u64);
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for e in std::fs::read_dir(from).expect("readdir") {
        let e = e.expect("entry");
        std::fs::copy(e.path(), to.join(e.file_name())).expect("copy");
    }
}

fn open_err(path: &Path) -> BagError {
    match BagReader::open(path) {
        Ok(_) => panic!("{} opened but should not", path.display()),
        Err(e) => e,
    }
}

#[test]
fn truncated_and_corrupt_files_give_clear_errors() {
    let fx = fixture();
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = std::fs::read(fx.root.join("mcap_plain/mcap_plain.mcap")).expect("read");
    // A recording cut off mid-way (no footer / summary).
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let e = open_err(&cut);
    assert!(matches!(e, BagError::Corrupt { .. }), "{e}");
    assert!(e.to_string().contains("truncated"), "{e}");
    // Same inside a bag directory.
    let bagdir = dir.path().join("mcap_plain");
    copy_dir(&fx.root.join("mcap_plain"), &bagdir);
    std::fs::write(bagdir.join("mcap_plain.mcap"), &bytes[..bytes.len() - 100]).expect("write");
    assert!(matches!(open_err(&bagdir), BagError::Corrupt { .. }));
    // Not an MCAP at all.
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"this is not a recording").expect("write");
    assert!(matches!(open_err(&junk), BagError::Corrupt { .. }));
    let junk = dir.path().join("junk.db3");
    std::fs::write(&junk, vec![7u8; 8192]).expect("write");
    let e = open_err(&junk);
    assert!(matches!(e, BagError::Corrupt { .. }), "{e}");
    // A chunk whose data is cut: the summary survives, the chunk read fails.
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("summary");
    let last = summary
        .chunk_indexes
        .iter()
        .max_by_key(|c| c.chunk_start_offset)
        .expect("chunk");
    let mut damaged = bytes.clone();
    // The length field of the chunk's first record now points far past its end.
    let at = last.compressed_data_offset().expect("offset") as usize + 1;
    damaged[at..at + 8].fill(0xAA);
    let p = dir.path().join("damaged.mcap");
    std::fs::write(&p, &damaged).expect("write");
    let reader = BagReader::open(&p).expect("summary is intact");
    let results: Vec<_> = reader.messages(&MessageFilter::all()).collect();
    let e = results
        .last()
        .expect("items")
        .as_ref()
        .expect_err("must end in an error");
    assert!(matches!(e, BagError::Corrupt { .. }), "{e}");
}

#[test]
fn unsupported_storage_compression_and_serialization_are_reported() {
    let fx = fixture();
    let dir = tempfile::tempdir().expect("tempdir");

    let missing = dir.path().join("no_such_bag");
    assert!(matches!(open_err(&missing), BagError::NotFound { .. }));
    let empty = dir.path().join("empty_dir");
    std::fs::create_dir(&empty).expect("mkdir");
    assert!(matches!(open_err(&empty), BagError::MissingMetadata { .. }));

    let edit_meta = |name: &str, from: &str, to: &str| -> PathBuf {
        let d = dir
            .path()
            .join(format!("{name}_{}", to.replace([' ', ':', '\n'], "_")));
        copy_dir(&fx.root.join(name), &d);
        let meta = std::fs::read_to_string(d.join("metadata.yaml")).expect("meta");
        assert!(meta.contains(from), "{from} in metadata");
        std::fs::write(d.join("metadata.yaml"), meta.replace(from, to)).expect("write");
        d
    };
    let d = edit_meta(
        "mcap_plain",
        "storage_identifier: mcap",
        "storage_identifier: rosbag_v2",
    );
    let e = open_err(&d);
    assert!(
        matches!(&e, BagError::UnsupportedStorage { storage_id, .. } if storage_id == "rosbag_v2"),
        "{e}"
    );
    let d = edit_meta("sqlite3", "compression_mode: ''", "compression_mode: FILE");
    assert!(matches!(
        open_err(&d),
        BagError::UnsupportedBagCompression { .. }
    ));
    let d = edit_meta("mcap_plain", "version: 9", "version: [9");
    assert!(matches!(open_err(&d), BagError::Metadata { .. }));
    let odd = dir.path().join("drive.bag");
    std::fs::write(&odd, b"#ROSBAG V2.0\n").expect("write");
    assert!(matches!(
        open_err(&odd),
        BagError::UnsupportedStorage { .. }
    ));

    // A split bag with a part missing.
    let d = dir.path().join("split_missing");
    copy_dir(&fx.root.join("split_mcap"), &d);
    std::fs::remove_file(d.join("split_mcap_1.mcap")).expect("rm");
    let e = open_err(&d);
    assert!(
        matches!(&e, BagError::MissingFile { file, .. } if file.ends_with("split_mcap_1.mcap")),
        "{e}"
    );

    // An MCAP chunk compression the reader does not know (same-length rename of "zstd").
    let mut bytes = std::fs::read(fx.root.join("mcap_zstd/mcap_zstd.mcap")).expect("read");
    let pat = b"\x04\x00\x00\x00zstd";
    let mut n = 0;
    for i in 0..bytes.len() - pat.len() {
        if &bytes[i..i + pat.len()] == pat {
            bytes[i + 4..i + 8].copy_from_slice(b"brot");
            n += 1;
        }
    }
    assert!(n >= 2, "found {n} compression strings");
    let p = dir.path().join("brot.mcap");
    std::fs::write(&p, &bytes).expect("write");
    let e = open_err(&p);
    assert!(
        matches!(&e, BagError::UnknownCompression { compression, .. } if compression == "brot"),
        "{e}"
    );

    // A topic recorded in another serialization format.
    let d = dir.path().join("json_topic");
    copy_dir(&fx.root.join("sqlite3"), &d);
    {
        let conn = rusqlite::Connection::open(d.join("sqlite3.db3")).expect("db");
        conn.execute(
            "UPDATE topics SET serialization_format = 'json' WHERE name = '/pose'",
            [],
        )
        .expect("update");
    }
    let reader = BagReader::open(d.join("sqlite3.db3")).expect("open");
    let first = reader
        .messages(&MessageFilter::all())
        .next()
        .expect("an item");
    assert!(
        matches!(&first, Err(BagError::UnsupportedSerialization { topic, format }) if topic == "/pose" && format == "json")
    );
    let n = reader
        .messages(&MessageFilter::all().with_topics(["/steering_angle"]))
        .count();
    assert_eq!(n, 100, "other topics still readable");
}

#[test]
fn decoding_as_the_wrong_type_is_an_error() {
    let fx = fixture();
    let reader = BagReader::open(fx.root.join("mcap_lz4")).expect("open");
    let filter = MessageFilter::all().with_topics(["/camera/image_raw/compressed"]);
    let msg = reader.messages(&filter).next().expect("one").expect("ok");
    let e = bag::decode::<Image>(&msg).expect_err("wrong type");
    match e {
        BagError::TypeMismatch {
            topic,
            expected,
            got,
        } => {
            assert_eq!(topic, "/camera/image_raw/compressed");
            assert_eq!(expected, "sensor_msgs/msg/Image");
            assert_eq!(got, "sensor_msgs/msg/CompressedImage");
        }
        other => panic!("{other}"),
    }
    assert!(bag::decode::<CompressedImage>(&msg).is_ok());
}

#[test]
fn older_sqlite_schemas_and_databases_without_time_index() {
    let fx = fixture();
    let dir = tempfile::tempdir().expect("tempdir");
    let src = fx.root.join("sqlite3/sqlite3.db3");
    // Foxy/Galactic layout: no schema / metadata / message_definitions
    // tables, topics without type_description_hash, filled from the rosbags file.
    let foxy = dir.path().join("foxy.db3");
    {
        let conn = rusqlite::Connection::open(&foxy).expect("db");
        conn.execute_batch(&format!(
            "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, \
               serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
             CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, \
               timestamp INTEGER NOT NULL, data BLOB NOT NULL);
             CREATE INDEX timestamp_idx ON messages (timestamp ASC);
             ATTACH DATABASE '{}' AS src;
             INSERT INTO topics SELECT id, name, type, serialization_format, offered_qos_profiles FROM src.topics;
             INSERT INTO messages SELECT id, topic_id, timestamp, data FROM src.messages;
             DETACH DATABASE src;",
            src.display()
        ))
        .expect("copy");
    }
    let reader = BagReader::open(&foxy).expect("open");
    let want = in_log_time_order(&fx.expected.messages);
    assert_same_series("foxy", &read_all(&reader, &MessageFilter::all()), &want);
    // Without the timestamp index the reader falls back to file (id) order.
    let noindex = dir.path().join("noindex.db3");
    std::fs::copy(&src, &noindex).expect("copy");
    {
        let conn = rusqlite::Connection::open(&noindex).expect("db");
        conn.execute_batch("DROP INDEX timestamp_idx;")
            .expect("drop index");
    }
    let reader = BagReader::open(&noindex).expect("open");
    let mut file_order = fx.expected.messages.clone();
    file_order.sort_by_key(|m| m.write_index);
    assert_same_series(
        "noindex",
        &read_all(&reader, &MessageFilter::all()),
        &file_order,
    );
    let (t0, t1) = (want[50].log_time_ns, want[300].log_time_ns);
    let windowed: Vec<Written> = file_order
        .iter()
        .filter(|m| m.log_time_ns >= t0 && m.log_time_ns < t1)
        .cloned()
        .collect();
    assert_same_series(
        "noindex window",
        &read_all(&reader, &MessageFilter::all().with_window(t0, t1)),
        &windowed,
    );
}
