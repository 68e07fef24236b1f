//! Reads rosbag2 bags written by the PyPI `rosbags` package
//! (`tools/write_test_bags.py`) and compares every value with what the
//! script says it wrote. Needs Python with `rosbags`: set E2E_STEER_PYTHON
//! (e.g. `/work/venv/bin/python` or the repository's `.venv/bin/python`).

use e2e_steer::bag::{self, BagError, BagMessage, BagReader, MessageFilter, StorageId};
use e2e_steer::msgs::{CanFrameMsg, CompressedImage, Float64, Image, PoseStamped};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

#[derive(Debug, Deserialize)]
struct Expected {
    topics: BTreeMap<String, String>,
    messages: Vec<Written>,
    bags: BTreeMap<String, WrittenBag>,
}

#[derive(Debug, Deserialize, Clone)]
struct Written {
    topic: String,
    #[serde(rename = "type")]
    ros_type: String,
    log_time_ns: u64,
    write_index: usize,
    cdr: String,
    fields: serde_json::Value,
}

#[derive(Debug, Deserialize)]
struct WrittenBag {
    storage: String,
    compression: String,
    files: Vec<String>,
    file_messages: Vec<Vec<usize>>,
}

struct Fixture {
    _dir: tempfile::TempDir,
    root: PathBuf,
    expected: Expected,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let python = std::env::var_os("E2E_STEER_PYTHON").unwrap_or_else(|| {
            panic!(
                "E2E_STEER_PYTHON is not set: these tests need a Python with the `rosbags` package \
                 (e.g. E2E_STEER_PYTHON=/work/venv/bin/python or .venv/bin/python from scripts/setup-venv.sh)"
            )
        });
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path().join("bags");
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/write_test_bags.py");
        let out = Command::new(&python)
            .arg(&script)
            .arg(&root)
            .output()
            .unwrap_or_else(|e| panic!("cannot run {python:?} {script:?}: {e}"));
        assert!(
            out.status.success(),
            "write_test_bags.py failed ({}):\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        let text = std::fs::read_to_string(root.join("expected.json")).expect("expected.json");
        let expected: Expected = serde_json::from_str(&text).expect("parse expected.json");
        Fixture { _dir: dir, root, expected }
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

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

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
            g.data == hex(&w.cdr),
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
            assert_eq!(m.data, hex(f["data"].as_str().expect("data")));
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
            assert_eq!(m.data, hex(f["data"].as_str().expect("data")));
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
