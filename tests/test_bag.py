"""Bags without ROS: the durable writer against a SIGKILL, repair, the readers, analysis of bags
with topics missing, files that are not bags."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hop_height.analyze import analyze
from hop_height.analyze import main as analyze_main
from hop_height.bag import BagError, DurableWriter, open_reader, repair, typestore
from hop_height.record import TopicRecord

STORAGES = ("mcap", "sqlite3")


def _float64(value: float) -> bytes:
    ts = typestore()
    return bytes(ts.serialize_cdr(ts.types["std_msgs/msg/Float64"](data=value), "std_msgs/msg/Float64"))


def _bag_values(bag: Path, topic: str) -> list[float]:
    with open_reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [float(reader.deserialize(raw, c.msgtype).data) for c, _, raw in reader.messages(connections=conns)]


def _mcap_values(bag: Path, topic: str) -> list[float]:
    """The independent reader (mcap + mcap-ros2-support), through the file's summary and index."""
    (path,) = list(bag.glob("*.mcap"))
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None
        return [float(m.data) for _, _, _, m in reader.iter_decoded_messages(topics=[topic])]


@pytest.mark.parametrize("storage", STORAGES)
def test_closed_bag_reads_back_in_both_readers(tmp_path, storage):
    bag = tmp_path / "bag"
    with DurableWriter(bag, storage) as w:
        conn = w.add_topic("/hop/x", "std_msgs/msg/Float64")
        for i in range(300):
            w.write(conn, 1_000 + i, _float64(i * 0.5))
            if i % 100 == 0:
                w.flush()
    assert _bag_values(bag, "/hop/x") == [i * 0.5 for i in range(300)]
    if storage == "mcap":
        assert _mcap_values(bag, "/hop/x") == [i * 0.5 for i in range(300)]
    with open_reader(bag) as reader:
        (conn,) = reader.connections
        assert conn.digest == typestore().hash_rihs01("std_msgs/msg/Float64")
        assert conn.msgdef.data.strip().startswith("float64 data")


KILLED_WRITER = textwrap.dedent("""
    import os, signal, sys, struct
    from hop_height.bag import DurableWriter, typestore
    ts = typestore()
    def f64(v):
        return bytes(ts.serialize_cdr(ts.types["std_msgs/msg/Float64"](data=v), "std_msgs/msg/Float64"))
    w = DurableWriter(sys.argv[1], sys.argv[2])
    w.open()
    conn = w.add_topic("/hop/x", "std_msgs/msg/Float64")
    for i in range(1000):
        w.write(conn, 10 + i, f64(float(i)))
    w.flush()
    for i in range(1000, 1500):   # written but never flushed: lost with the kill, as expected
        w.write(conn, 10 + i, f64(float(i)))
    os.kill(os.getpid(), signal.SIGKILL)
""")


@pytest.mark.parametrize("storage", STORAGES)
def test_sigkill_then_repair_recovers_every_flushed_message(tmp_path, storage):
    bag = tmp_path / "bag"
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(bag), storage], timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError, match="hop-bag repair"):
        with open_reader(bag):
            pass
    result = repair(bag)
    assert result.out == tmp_path / "bag-repaired" and result.storage == storage
    values = _bag_values(result.out, "/hop/x")
    assert values[:1000] == [float(i) for i in range(1000)]   # every flushed message, in order
    assert values == [float(i) for i in range(len(values))]   # and nothing made up
    if storage == "mcap":
        assert _mcap_values(result.out, "/hop/x") == values
    assert not (bag / "metadata.yaml").exists()              # the damaged bag is left as it was
    with pytest.raises(BagError, match="exists"):
        repair(bag)


def test_repair_of_a_truncated_mcap_stops_at_the_last_complete_chunk(tmp_path):
    bag = tmp_path / "bag"
    with DurableWriter(bag, "mcap") as w:
        conn = w.add_topic("/hop/x", "std_msgs/msg/Float64")
        for chunk in range(3):
            for i in range(100):
                w.write(conn, 1 + chunk * 100 + i, _float64(chunk * 100 + i))
            w.flush()
    (path,) = list(bag.glob("*.mcap"))
    data = path.read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    # half-way through the third chunk: the power went off while it was being written
    third = data.rfind(b"\x06", 0, data.find(b"\x08", len(data) // 2))
    (cut / "cut.mcap").write_bytes(data[:third + 200])
    result = repair(cut)
    assert _bag_values(result.out, "/hop/x") == [float(i) for i in range(200)]
    assert any("dropped" in n for n in result.notes)


def test_not_a_bag_gives_a_clear_error(tmp_path, capsys):
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "metadata.yaml").write_text("this: is not a bag\n")
    with pytest.raises(BagError, match="not a readable rosbag2 bag"):
        with open_reader(junk):
            pass
    noise = tmp_path / "noise.mcap"
    noise.write_bytes(np.random.default_rng(1).bytes(4096))
    with pytest.raises(BagError, match="not an MCAP file"):
        repair(noise)
    fake_db = tmp_path / "db"
    fake_db.mkdir()
    (fake_db / "db.db3").write_bytes(b"not sqlite at all" * 100)
    with pytest.raises(BagError, match="not a readable sqlite3 bag"):
        repair(fake_db)
    with pytest.raises(BagError, match="no such"):
        with open_reader(tmp_path / "missing"):
            pass
    assert analyze_main([str(junk)]) == 2
    assert "hop-analyze:" in capsys.readouterr().err


def _joint_state(t_s: float, q: tuple[float, float], qd: tuple[float, float]) -> bytes:
    ts = typestore()
    T = ts.types
    msg = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(t_s),
                                                                               nanosec=int(round((t_s % 1) * 1e9))),
                                        frame_id=""),
        name=["joint1", "joint2"], position=np.array(q), velocity=np.array(qd), effort=np.zeros(2))
    return bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def test_bag_with_only_joint_states_gives_what_it_can(tmp_path):
    bag = tmp_path / "bag"
    with DurableWriter(bag, "sqlite3") as w:
        conn = w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for i in range(500):
            t = i * 0.002
            a = 0.8 + 0.1 * np.sin(2 * np.pi * t)
            w.write(conn, 1_000_000_000 + i * 2_000_000, _joint_state(t, (a, -a), (0.0, 0.0)))
    result = analyze(bag)
    assert result.rows == [] and "hops.csv" not in {p.name for p in result.out.iterdir()}
    assert set(result.figures) == {"leg.png", "timing.png"}
    assert any("/hop/hop_report" in n for n in result.notes)
    assert any("/hop/current_cmd" in n for n in result.notes)
    assert result.timing is not None
    assert np.allclose(result.timing.period_ms, 2.0)    # receive times 2 ms apart
    assert len(result.timing.latency_ms) == 0            # no commands, no latency
    report = (result.out / "report.md").read_text()
    assert "no /hop/hop_report in the bag" in report and "![" in report


def test_sequence_gaps_are_counted_only_with_one_publisher():
    rec = TopicRecord("/hop/x", "std_msgs/msg/Float64", None)
    rec.publishers_seen(1)
    for seq in (5, 6, 7, 10, 11):      # the first one seen is 5: what came before the recorder is not "missed"
        rec.received(seq)
    assert (rec.count, rec.missed) == (5, 2)
    rec.received(1)                     # the publisher restarted
    rec.received(2)
    assert rec.missed == 2
    rec.publishers_seen(2)              # two publishers interleave their numbers
    for seq in (3, 1, 4, 2):
        rec.received(seq)
    assert rec.missed == 2 and rec.count == 11


def _ros2_bag_record_layout(folder: Path, messages: list[tuple[str, str, object, int]]) -> None:
    """A bag in the layout `ros2 bag record` writes in Jazzy (there is no ros2 here): <name>_0.mcap
    with the "ros2" profile and zstd chunks, written by the mcap library's own ROS 2 writer, and a
    version 9 metadata.yaml."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer as McapRos2Writer

    ts = typestore()
    folder.mkdir()
    counts: dict[str, tuple[str, int]] = {}
    with (folder / f"{folder.name}_0.mcap").open("wb") as f:
        w = McapRos2Writer(f, compression=CompressionType.ZSTD, chunk_size=4096)
        schemas = {}
        for topic, msgtype, msg, t_ns in messages:
            if msgtype not in schemas:
                schemas[msgtype] = w.register_msgdef(msgtype, ts.generate_msgdef(msgtype, ros_version=2)[0])
            w.write_message(topic, schemas[msgtype], msg, log_time=t_ns, publish_time=t_ns)
            counts[topic] = (msgtype, counts.get(topic, (msgtype, 0))[1] + 1)
        w.finish()
    start, end = messages[0][3], messages[-1][3]
    topics = "\n".join(
        f"    - topic_metadata:\n        name: {t}\n        type: {m}\n        serialization_format: cdr\n"
        f"        offered_qos_profiles: []\n        type_description_hash: {ts.hash_rihs01(m)}\n"
        f"      message_count: {n}" for t, (m, n) in counts.items())
    (folder / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  duration:\n"
        f"    nanoseconds: {end - start}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n"
        f"  message_count: {len(messages)}\n  topics_with_message_count:\n{topics}\n"
        "  compression_format: \"\"\n  compression_mode: \"\"\n"
        f"  relative_file_paths:\n    - {folder.name}_0.mcap\n  files:\n    - path: {folder.name}_0.mcap\n"
        f"      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n"
        f"        nanoseconds: {end - start}\n      message_count: {len(messages)}\n"
        "  custom_data: ~\n  ros_distro: jazzy\n")


def test_a_bag_in_the_layout_of_ros2_bag_record_is_analysed(tmp_path):
    from hop_height.report import HOP_REPORT_FIELDS
    labels = lambda names: {"dim": [{"label": n, "size": 1, "stride": 1} for n in names], "data_offset": 0}  # noqa: E731
    msgs = []
    t0 = 1_700_000_000_000_000_000
    for i in range(400):
        t = i * 0.002
        stamp = {"sec": int(t), "nanosec": int(round((t % 1) * 1e9))}
        msgs.append(("/joint_states", "sensor_msgs/msg/JointState",
                     {"header": {"stamp": stamp, "frame_id": ""}, "name": ["joint1", "joint2"],
                      "position": [0.8, -0.8], "velocity": [0.0, 0.0], "effort": []}, t0 + i * 2_000_000))
        msgs.append(("/hop/current_cmd", "std_msgs/msg/Float64MultiArray",
                     {"layout": {"dim": [{"label": "current_a", "size": 2, "stride": 2},
                                         {"label": "joint_state_stamp", "size": stamp["sec"],
                                          "stride": stamp["nanosec"]}], "data_offset": 0},
                      "data": [1.0, -1.0]}, t0 + i * 2_000_000 + 600_000))
    report = dict.fromkeys(HOP_REPORT_FIELDS, 0.0) | {"target_m": 0.5, "predicted_m": 0.5, "measured_m": 0.48,
                                                     "k_n_per_m": 1200.0, "h_b_m": 0.3, "t_bottom_s": 0.2,
                                                     "t_landing_s": 0.7, "peak_current_a": 30.0}
    msgs.append(("/hop/hop_report", "std_msgs/msg/Float64MultiArray",
                 {"layout": labels(HOP_REPORT_FIELDS), "data": [report[k] for k in HOP_REPORT_FIELDS]},
                 t0 + 350 * 2_000_000))
    msgs.sort(key=lambda m: m[3])
    bag = tmp_path / "rosbag2_2026_12_13-10_00_00"
    _ros2_bag_record_layout(bag, msgs)
    result = analyze(bag)
    assert len(result.rows) == 1
    row = result.rows[0]
    assert (row.target_m, row.measured_m, row.k_n_per_m) == (0.5, 0.48, 1200.0) and np.isnan(row.true_m)
    assert result.timing is not None
    assert np.allclose(result.timing.latency_ms, 0.6) and len(result.timing.latency_ms) == 400
    assert any("/hop/sim/truth" in n for n in result.notes)
    lines = (result.out / "hops.csv").read_text().splitlines()
    assert lines[0].startswith("hop,t_landing_s") and lines[1].split(",")[5] == "0.4800"
    # the same bag, cut where a power failure might: repair reads its zstd chunks up to the cut
    data = (bag / f"{bag.name}_0.mcap").read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut_0.mcap").write_bytes(data[:int(len(data) * 0.6)])
    repaired = repair(cut)
    assert 0 < repaired.topics["/joint_states"] < 400
    with open_reader(repaired.out) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        stamps = [reader.deserialize(raw, c.msgtype).header.stamp.nanosec for c, _,
                  raw in reader.messages(connections=conns)]
    assert stamps == [i * 2_000_000 for i in range(len(stamps))]


def test_a_sqlite3_bag_in_the_layout_of_ros2_bag_record_is_read(tmp_path):
    """ros2 bag record (sqlite3) names its file <bag>_0.db3 and writes ros_distro: jazzy; the schema
    (version 4, with the metadata table) is the one rosbags writes."""
    import yaml
    bag = tmp_path / "rosbag2_2026_12_13-11_00_00"
    with DurableWriter(bag, "sqlite3") as w:
        conn = w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for i in range(50):
            w.write(conn, 5_000_000_000 + i * 2_000_000, _joint_state(i * 0.002, (0.8, -0.8), (0.0, 0.0)))
    (bag / f"{bag.name}.db3").rename(bag / f"{bag.name}_0.db3")
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = [f"{bag.name}_0.db3"]
    info["files"][0]["path"] = f"{bag.name}_0.db3"
    info["ros_distro"] = "jazzy"
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    result = analyze(bag)
    assert result.timing is not None and len(result.timing.period_ms) == 49
    assert "leg.png" in result.figures
