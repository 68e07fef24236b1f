//! Reading throughput of the rosbag2 reader: reads every message of a bag,
//! decodes CompressedImage and can_msgs/Frame messages, and prints MB/s and
//! how many times faster than real time that is.
//!
//! ```text
//! /work/venv/bin/python tools/write_test_bags.py --big 20 /tmp/bigbags
//! cargo run --example bag_throughput -- /tmp/bigbags/big_mcap_zstd
//! ```

use e2e_steer::bag::{self, BagReader, MessageFilter};
use e2e_steer::msgs::{CanFrameMsg, CompressedImage};
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(!paths.is_empty(), "usage: bag_throughput BAG [BAG...]");
    for path in paths {
        let t0 = Instant::now();
        let reader = BagReader::open(&path)?;
        let open_s = t0.elapsed().as_secs_f64();
        let (mut n, mut bytes, mut images, mut frames) = (0u64, 0u64, 0u64, 0u64);
        let t1 = Instant::now();
        for msg in reader.messages(&MessageFilter::all()) {
            let msg = msg?;
            n += 1;
            bytes += msg.data.len() as u64;
            match &*msg.ros_type {
                "sensor_msgs/msg/CompressedImage" => {
                    let m: CompressedImage = bag::decode(&msg)?;
                    images += u64::from(!m.data.is_empty());
                }
                "can_msgs/msg/Frame" => {
                    let m: CanFrameMsg = bag::decode(&msg)?;
                    frames += u64::from(bag::to_can_frame(&m)?.is_some());
                }
                _ => {}
            }
        }
        let read_s = t1.elapsed().as_secs_f64();
        let rec_s = reader.duration_ns() as f64 * 1e-9;
        let mb = bytes as f64 / 1e6;
        println!(
            "{path}: {} {} file(s), {n} messages ({images} images, {frames} CAN frames), {mb:.1} MB \
             over {rec_s:.2} s recorded; open {:.1} ms, read+decode {read_s:.3} s = {:.0} MB/s, {:.0}x real time",
            reader.storage().as_str(),
            reader.file_count(),
            open_s * 1e3,
            mb / read_s,
            rec_s / read_s,
        );
    }
    Ok(())
}
