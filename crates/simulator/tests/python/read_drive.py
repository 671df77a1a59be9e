"""Reads a simulated drive with the independent Python readers and prints per-topic counts as
JSON: MCAP through `mcap` + `mcap-ros2-support`, ROS1 bags through `rosbags`. Every message is
decoded; for bags the carried definitions' MD5 sums are checked against the ones rosbags
computes. Used by tests/python_readers.rs."""

import json
import sys


def read_mcap(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts, fields = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/lidar/points":
                fields[channel.topic] = [x.name for x in decoded.fields]
            if channel.topic == "/camera/image_raw":
                assert decoded.encoding == "rgb8"
                assert len(decoded.data) == decoded.step * decoded.height
    return counts, fields


def read_bag(path):
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = get_typestore(Stores.EMPTY)
    counts, fields, digests = {}, {}, {}
    with Reader(path) as reader:
        for c in reader.connections:
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        for c in reader.connections:
            digests[c.msgtype] = (c.digest, store.generate_msgdef(c.msgtype)[1])
        for c, _t, raw in reader.messages():
            msg = store.deserialize_ros1(raw, c.msgtype)
            counts[c.topic] = counts.get(c.topic, 0) + 1
            if c.topic == "/lidar/points":
                fields[c.topic] = [x.name for x in msg.fields]
    bad = {t: d for t, d in digests.items() if d[0] != d[1]}
    assert not bad, f"MD5 mismatch (carried, computed): {bad}"
    return counts, fields


if __name__ == "__main__":
    path = sys.argv[1]
    counts, fields = (read_bag if path.endswith(".bag") else read_mcap)(path)
    print(json.dumps({"counts": counts, "fields": fields}, sort_keys=True))
