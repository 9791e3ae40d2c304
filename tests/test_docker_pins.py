"""The Docker images install the same versions as requirements.lock (no silent drift)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Packages whose rig version deliberately differs from the x86_64 lock, with the reason.
RIG_EXCEPTIONS = {"torch": "Pi 4 Cortex-A72: 2.11.0 is a release known to run (FACTS.md s. 7)"}


def lock_pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.split("#")[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            pins[re.sub(r"\[.*\]", "", name).lower().replace("_", "-")] = version
    return pins


def dockerfile_pins(path: Path) -> dict[str, str]:
    text = path.read_text()
    return {
        m.group(1).lower().replace("_", "-"): m.group(2)
        for m in re.finditer(r"(?<![\w.-])([A-Za-z0-9_.-]+)==([0-9][\w.+-]*)", text)
    }


def test_lock_pins_every_top_level_requirement():
    pins = lock_pins()
    for line in (ROOT / "requirements.in").read_text().splitlines():
        line = line.split("#")[0].strip()
        if not line:
            continue
        name, version = line.split("==")
        name = re.sub(r"\[.*\]", "", name).lower().replace("_", "-")
        assert pins.get(name) == version, (
            f"{name}: requirements.in {version} vs lock {pins.get(name)}"
        )


def test_rig_image_pins_match_lock():
    pins = lock_pins()
    rig = dockerfile_pins(ROOT / "docker" / "rig.Dockerfile")
    assert {"smbus2", "pyserial", "odrive", "imufusion", "torch"} <= set(rig)
    for name, version in rig.items():
        if name in RIG_EXCEPTIONS:
            assert version != "", RIG_EXCEPTIONS[name]
            continue
        assert name in pins, f"rig image pins {name} which requirements.lock lacks"
        assert pins[name] == version, f"{name}: rig {version} != lock {pins[name]}"


def test_rig_torch_is_not_a_known_bad_release_for_the_pi():
    rig = dockerfile_pins(ROOT / "docker" / "rig.Dockerfile")
    bad = {"2.0.0", "2.4.0", "2.6.0", "2.10.0"}
    assert rig["torch"] not in bad


def test_sim_image_installs_the_lock():
    text = (ROOT / "docker" / "sim.Dockerfile").read_text()
    assert "-r requirements.lock" in text
    assert "scripts/setup.sh" in text
    # Any explicit pin in the sim image must agree with the lock too.
    pins = lock_pins()
    for name, version in dockerfile_pins(ROOT / "docker" / "sim.Dockerfile").items():
        assert pins.get(name) == version, f"{name}: sim image {version} != lock {pins.get(name)}"
