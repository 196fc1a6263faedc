"""The packages as floors: hop_vmc at the bottom, hop_height and hop_driver on it, hop_sim (every
stand-in for the robot) at the top. Each import of another hop package is declared in the
importer's package.xml, the declarations form no cycle, and the driver knows no emulated drive;
the stand-in's own command, `emulated_driver_node`, configures the unchanged driver node."""

from __future__ import annotations

import ast
import os
import re
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

from hop_vmc.config import load_parameters

from graph import stop_process

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
PACKAGES = ("hop_vmc", "hop_height", "hop_driver", "hop_sim")
BIN = Path(sys.executable).parent


def _imported_packages(package: str) -> dict[str, set[str]]:
    """Every hop package a module of `package` imports (at its top or inside a function): module -> packages."""
    found: dict[str, set[str]] = {}
    for path in sorted((SRC / package / package).glob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
        found[path.name] = {n for n in names if n in PACKAGES and n != package}
    return found


def _declared(package: str) -> set[str]:
    root = ET.parse(SRC / package / "package.xml").getroot()
    return {e.text.strip() for tag in ("depend", "exec_depend", "build_depend") for e in root.iter(tag)
            if e.text and e.text.strip() in PACKAGES}


def test_every_import_of_another_hop_package_is_declared_in_package_xml():
    for package in PACKAGES:
        declared = _declared(package)
        undeclared = {m: sorted(p - declared) for m, p in _imported_packages(package).items() if p - declared}
        assert not undeclared, f"{package} imports without an exec_depend in its package.xml: {undeclared}"


def test_the_packages_form_floors_without_a_cycle():
    deps = {p: _declared(p) for p in PACKAGES}
    assert deps["hop_vmc"] == set()                       # the bottom
    assert deps["hop_driver"] == {"hop_vmc"}              # the driver stands on the core alone
    assert {"hop_vmc", "hop_height", "hop_driver"} <= deps["hop_sim"]   # the top: the stand-ins and compositions
    assert not any("hop_sim" in d for p, d in deps.items() if p != "hop_sim")
    floor: dict[str, int] = {}

    def depth(p: str, seen: tuple[str, ...] = ()) -> int:
        assert p not in seen, f"package cycle: {' -> '.join(seen + (p,))}"
        if p not in floor:
            floor[p] = 1 + max((depth(d, seen + (p,)) for d in deps[p]), default=0)
        return floor[p]

    assert [depth(p) for p in PACKAGES] == [1, 2, 2, 3]


#: A house a newcomer can change (issue 23): no function longer, no module docstring longer
MAX_FUNCTION_LINES, MAX_DOCSTRING_LINES = 60, 12


def test_no_function_is_over_60_lines_and_no_module_docstring_over_12():
    long = []
    for path in sorted(SRC.glob("hop_*/hop_*/*.py")):
        tree = ast.parse(path.read_text(), str(path))
        doc = ast.get_docstring(tree)
        if doc and len(doc.splitlines()) > MAX_DOCSTRING_LINES:
            long.append(f"{path.name}: docstring of {len(doc.splitlines())} lines")
        long += [f"{path.name}: {n.name} of {n.end_lineno - n.lineno + 1} lines" for n in ast.walk(tree)
                 if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
                 and n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long


def test_the_driver_package_knows_no_emulated_drive():
    """Nothing of the stand-ins in hop_driver: no module, import or parameter names one; the word
    is left only where the hop_unix bus says who is on it."""
    for path in sorted((SRC / "hop_driver" / "hop_driver").glob("*.py")):
        text = path.read_text()
        assert not re.search(r"\bhop_sim\b|emulator|in_process|PolledBus", text), path.name
        if path.name != "unixbus.py":
            assert "emulat" not in text.lower(), path.name
    assert not [k for k in load_parameters(REPO / "config" / "driver.yaml", "hop_driver") if "emulat" in k]


def test_the_emulated_driver_node_configures_the_driver_on_its_own_bus(tmp_path):
    """`ros2 run hop_sim emulated_driver_node` (what the driver's `emulate: true` was): the driver
    node, config/driver.yaml as shipped (socketcan can0), its bus handed in with two emulated drives."""
    log = tmp_path / "driver.txt"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
               PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([str(BIN / "emulated_driver_node"), "--ros-args", "--params-file",
                             str(REPO / "config" / "driver.yaml"), "-p", "autostart:=true"],
                            stdout=log.open("w"), stderr=subprocess.STDOUT, env=env)
    try:
        for _ in range(600):   # up to 60 s: a loaded machine imports slowly
            if "configured" in log.read_text() or proc.poll() is not None:
                break
            time.sleep(0.1)
        text = log.read_text()
        assert "drives [1, 2] on polled" in text and "configured, mode 10" in text, text
    finally:
        stop_process(proc, signal.SIGINT, 10)
    assert proc.returncode == 0, log.read_text()
    assert "drives disabled, bus closed" in log.read_text()


def test_every_command_of_every_package_is_installed():
    """Each console script a setup.py declares is in the environment (make venv installs the
    packages one at a time, so one that moved between packages is not lost with the old owner)."""
    missing = []
    for package in PACKAGES:
        text = (SRC / package / "setup.py").read_text()
        scripts = text.split('"console_scripts": [', 1)[1].split("]", 1)[0]
        for name in re.findall(r'"([\w-]+) = [\w.]+:\w+"', scripts):
            if not (BIN / name).exists():
                missing.append(f"{package}: {name}")
    assert not missing, f"not installed (make venv): {missing}"
