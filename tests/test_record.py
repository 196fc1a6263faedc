"""hop-record against a live graph: what was published is what is in the bag, after Ctrl-C, after
SIGTERM, and (through hop-bag repair) after SIGKILL; read back with rosbags and with the
independent mcap reader. The recorder is stopped by its PID in every case."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from graph import Probe
from hop_height.bag import open_reader

COUNT = 1500
TOPIC = "/hop/test/counter"      # not in the hop interface: found by the recorder's discovery of /hop/


@contextmanager
def recorder(venv_bin: Path, bag: Path, storage: str, log: Path) -> Iterator[subprocess.Popen]:
    handle = log.open("w")
    proc = subprocess.Popen([str(venv_bin / "hop-record"), "--out", str(bag), "--storage", storage,
                             "--ros-args", "-p", "record.flush_period_s:=0.2"],
                            stdout=handle, stderr=subprocess.STDOUT, env=dict(os.environ), start_new_session=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)
        handle.close()


@pytest.fixture
def probe():
    p = Probe("record_probe")
    yield p
    p.close()


def publish_counter(probe: Probe, count: int) -> None:
    """Int32 0..count-1 on TOPIC, reliable and keep-all, once the recorder is matched."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE)
    pub = probe.node.create_publisher(Int32, TOPIC, qos)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "the recorder never subscribed to a new /hop/ topic"
        probe.spin_for(0.05)
    probe.spin_for(0.3)
    for i in range(count):
        pub.publish(Int32(data=i))
        if i % 50 == 0:
            probe.spin_for(0.02)   # about 2 kHz: four times the control rate


def bag_counter(bag: Path) -> list[int]:
    with open_reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == TOPIC]
        assert conns and conns[0].msgtype == "std_msgs/msg/Int32"
        return [int(reader.deserialize(raw, c.msgtype).data) for c, _, raw in reader.messages(connections=conns)]


def mcap_counter(bag: Path) -> list[int]:
    (path,) = list(bag.glob("*.mcap"))
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [int(m.data) for _, _, _, m in reader.iter_decoded_messages(topics=[TOPIC])]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_stop_closes_the_bag_with_every_message(tmp_path, venv_bin, probe, storage, stop):
    bag = tmp_path / "bag"
    with recorder(venv_bin, bag, storage, tmp_path / "record.log") as proc:
        publish_counter(probe, COUNT)
        probe.spin_for(1.5)              # at least one /diagnostics of the recorder
        proc.send_signal(stop)
        assert proc.wait(timeout=30) == 0
    log = (tmp_path / "record.log").read_text()
    assert (bag / "metadata.yaml").exists(), log
    assert bag_counter(bag) == list(range(COUNT)), log
    if storage == "mcap":
        assert mcap_counter(bag) == list(range(COUNT))
    assert f"{TOPIC}: {COUNT} messages, 0 missed" in log
    with open_reader(bag) as reader:   # the recorder's own report went into the bag too
        conns = [c for c in reader.connections if c.topic == "/diagnostics"]
        statuses = [s for c, _, raw in reader.messages(connections=conns)
                    for s in reader.deserialize(raw, c.msgtype).status if s.name.endswith("hop_record")]
    assert statuses and any(kv.key == f"{TOPIC} missed" for kv in statuses[-1].values)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_then_repair_keeps_what_was_flushed(tmp_path, venv_bin, probe, storage):
    bag = tmp_path / "bag"
    with recorder(venv_bin, bag, storage, tmp_path / "record.log") as proc:
        publish_counter(probe, COUNT)
        probe.spin_for(1.5)              # several flush periods (0.2 s) after the last message
        proc.kill()
        assert proc.wait(timeout=30) == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    out = tmp_path / "repaired"
    done = subprocess.run([str(venv_bin / "hop-bag"), "repair", str(bag), "--out", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert f"into {out}" in done.stdout
    assert bag_counter(out) == list(range(COUNT))
    if storage == "mcap":
        assert mcap_counter(out) == list(range(COUNT))
    info = subprocess.run([str(venv_bin / "hop-bag"), "info", str(out)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and TOPIC in info.stdout


def test_bad_storage_is_refused(tmp_path, venv_bin):
    done = subprocess.run([str(venv_bin / "hop-record"), "--out", str(tmp_path / "b"), "--ros-args", "-p",
                           "record.storage:=zip"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "record.storage must be one of" in done.stderr + done.stdout
    assert not (tmp_path / "b").exists()
