"""The documentation as a newcomer meets it: a short README whose links lead somewhere, the
parameter tables generated and not stale, the viewer files well-formed, and the network settings
that the multi-machine docs describe (what can be checked on one machine, over loopback)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml
from conftest import REPO

DOCS = REPO / "docs"
README_LIMIT_BYTES = 10 * 1024


def _markdown_files() -> list[Path]:
    return [REPO / "README.md", *sorted(DOCS.glob("*.md"))]


def test_the_readme_is_short_and_starts_with_the_two_commands():
    text = (REPO / "README.md").read_text()
    assert len(text.encode()) <= README_LIMIT_BYTES, f"README.md is {len(text.encode())} bytes"
    first = text.index("## Two commands")
    assert text.index("make demo", first) < text.index("make test", first) < text.index("## Commanding a height")


@pytest.mark.parametrize("path", _markdown_files(), ids=lambda p: p.name)
def test_every_relative_link_leads_to_a_file(path):
    text = path.read_text()
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    broken = [link for link in links if "://" not in link and not (path.parent / link).exists()]
    assert not broken, f"{path.name}: {broken}"


def test_the_parameter_tables_are_generated_and_not_stale():
    from hop_sim.param_docs import ALL_SPECS, parameters_markdown

    committed = (DOCS / "parameters.md").read_text()
    assert committed == parameters_markdown(), "docs/parameters.md is stale: run make docs"
    missing = [name for name in ALL_SPECS if f"`{name}`" not in committed]
    assert not missing


def test_the_generator_refuses_a_parameter_without_a_description(tmp_path):
    from hop_sim.param_docs import parameters_markdown

    for name in ("robot.yaml", "sim.yaml", "driver.yaml", "emulated_drives.yaml", "record.yaml"):
        (tmp_path / name).write_text((REPO / "config" / name).read_text())
    (tmp_path / "record.yaml").write_text("/**:\n  ros__parameters:\n    record:\n      surprise: 1\n")
    with pytest.raises(ValueError, match="record.surprise"):
        parameters_markdown(tmp_path)


def test_the_viewer_files_show_the_leg_markers():
    rviz = yaml.safe_load((DOCS / "viewers/hop.rviz").read_text())
    manager = rviz["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "world"
    markers = [d for d in manager["Displays"] if d["Class"] == "rviz_default_plugins/MarkerArray"]
    assert markers and markers[0]["Topic"]["Value"] == "/hop/leg_markers"
    fox = json.loads((DOCS / "viewers/foxglove_layout.json").read_text())
    panels = fox["configById"]
    three_d = [c for k, c in panels.items() if k.startswith("3D!")]
    assert three_d and three_d[0]["topics"]["/hop/leg_markers"]["visible"] and three_d[0]["followTf"] == "world"

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(fox["layout"])) == sorted(panels)   # every panel placed, none missing


def test_the_launchers_keep_the_users_network_settings(monkeypatch):
    sys.path.insert(0, str(REPO / "launch"))
    try:
        import launcher
    finally:
        sys.path.remove(str(REPO / "launch"))
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    assert launcher.environment()["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.168.1.20;robot.local")
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    env = launcher.environment()
    assert (env["ROS_AUTOMATIC_DISCOVERY_RANGE"], env["ROS_STATIC_PEERS"], env["ROS_DOMAIN_ID"]) == \
        ("SUBNET", "192.168.1.20;robot.local", "42")
    assert launcher.environment(7)["ROS_DOMAIN_ID"] == "7"   # --domain-id on the launcher's command line


PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node("remote_operator")
    pub = node.create_publisher(Float64, "/hop/doc_probe", 10)
    deadline = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < deadline:
        pub.publish(Float64(data=0.4))
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()
""")


def _listen(domain_id: int, seconds: float, stop_when_heard: bool) -> int:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("doc_listener", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    heard: list[float] = []
    node.create_subscription(Float64, "/hop/doc_probe", lambda m: heard.append(m.data), 10)
    try:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not (stop_when_heard and heard):
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return len(heard)


def test_static_peers_on_loopback_connect_and_another_domain_hears_nothing():
    """A 'second machine' (another process) with ROS_STATIC_PEERS=127.0.0.1 and LOCALHOST reaches
    our node in the same domain; a listener in another domain hears nothing while it publishes."""
    domain = int(os.environ["ROS_DOMAIN_ID"])
    other = (domain + 50) % 100 + 1
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "127.0.0.1",
           "ROS_DOMAIN_ID": str(domain)}
    proc = subprocess.Popen([sys.executable, "-c", PUBLISHER, "120"], env=env)
    try:
        assert _listen(domain, 90.0, stop_when_heard=True) > 0   # same domain: heard (as soon as discovered)
        assert proc.poll() is None                              # still publishing while the other listens
        assert _listen(other, 3.0, stop_when_heard=False) == 0
        assert _listen(domain, 90.0, stop_when_heard=True) > 0   # and it was still there to be heard
    finally:
        proc.terminate()
        proc.wait(timeout=30)
