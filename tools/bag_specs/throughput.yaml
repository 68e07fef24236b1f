# Throughput bags for the rosbag2 reader (docs/performance.md, section 4):
# 20 s of 30 Hz CompressedImage frames of 400 KB of incompressible bytes
# (the size of a 1920x1208 JPEG) and 100 Hz can_msgs/Frame, in MCAP
# (uncompressed and zstd chunks, rosbags' 1 MiB chunks) and sqlite3.
#   tools/write_bag.py tools/bag_specs/throughput.yaml /tmp/bigbags
# writes /tmp/bigbags/big_mcap, big_mcap_zstd and big_sqlite3 (240 MB each).
description: reader throughput bags (docs/performance.md)
typestore: jazzy
seed: 7
order: log_time
topics:
  - {name: /camera/image_raw/compressed, type: sensor_msgs/msg/CompressedImage}
  - {name: /pacmod/can_tx, type: can_msgs/msg/Frame}
messages:
  - topic: /camera/image_raw/compressed
    log_ns: 1700000000123456789
    repeat: {count: 600, period_ns: 33333333}
    random: 400000
  - topic: /pacmod/can_tx
    log_ns: 1700000000123456789
    repeat: {count: 2000, period_ns: 10000000}
    id: 0x22C
    data: [0, 0, 0, 0, 0, 0, 0, 0]
bags:
  big_mcap: {storage: mcap}
  big_mcap_zstd: {storage: mcap, compression: zstd}
  big_sqlite3: {storage: sqlite3}
