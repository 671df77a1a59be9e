#!/usr/bin/env python3
"""Wraps the ROS1 payloads `bench_gen` wrote (`<name>_ros1.stream`) into a ROS1 bag.

The container is written by the independent `rosbags.rosbag1.Writer` (uncompressed chunks of
its default 1 MiB), which takes each connection's message definition and md5sum from its
ROS1 Noetic type store, so `rosbags` itself can read the bag back.

Stream framing (little endian): the line `RTSTREAM1`, one line per topic `index name ros1_type`,
an empty line, then records `u8 topic index, u64 log time ns, u32 length, payload`.

    scripts/bench_gen.py IN.stream OUT.bag
"""

import struct
import sys
from pathlib import Path

from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

# The ROS1 Noetic type store does not ship tf2_msgs; this is its standard definition.
TF2_TFMESSAGE_MSG = 'geometry_msgs/TransformStamped[] transforms\n'


def ros2_name(ros1_type: str) -> str:
    package, name = ros1_type.split('/')
    return f'{package}/msg/{name}'


def convert(stream_path: Path, bag_path: Path) -> int:
    typestore = get_typestore(Stores.ROS1_NOETIC)
    if 'tf2_msgs/msg/TFMessage' not in typestore.fielddefs:
        typestore.register(get_types_from_msg(TF2_TFMESSAGE_MSG, 'tf2_msgs/msg/TFMessage'))
    partial = bag_path.with_suffix('.bag.partial')
    partial.unlink(missing_ok=True)
    count = 0
    with stream_path.open('rb') as src:
        if src.readline() != b'RTSTREAM1\n':
            raise SystemExit(f'{stream_path}: not a bench_gen stream')
        topics = []
        while (line := src.readline().decode()) != '\n':
            index, name, ros1_type = line.split()
            topics.append((int(index), name, ros1_type))
        writer = Writer(partial)
        writer.open()
        connections = {}
        try:
            head = struct.Struct('<BQI')
            while hdr := src.read(head.size):
                topic, log_time, size = head.unpack(hdr)
                data = src.read(size)
                if len(data) != size:
                    raise SystemExit(f'{stream_path}: truncated record')
                if topic not in connections:
                    _, name, ros1_type = topics[topic]
                    connections[topic] = writer.add_connection(
                        name,
                        ros2_name(ros1_type),
                        typestore=typestore,
                        latching=1 if name == '/tf_static' else None,
                    )
                writer.write(connections[topic], log_time, data)
                count += 1
        finally:
            writer.close()
    partial.rename(bag_path)
    return count


def main() -> None:
    if len(sys.argv) != 3:
        raise SystemExit('usage: bench_gen.py IN.stream OUT.bag')
    count = convert(Path(sys.argv[1]), Path(sys.argv[2]))
    print(f'{sys.argv[2]}: {count} messages')


if __name__ == '__main__':
    main()
