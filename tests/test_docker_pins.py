"""The Docker images install the same versions as requirements.lock (no silent drift)."""

from __future__ import annotations

import itertools
import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "docker" / "rig.Dockerfile"
#: Packages whose rig version deliberately differs from the x86_64 lock: (rig version, reason).
RIG_EXCEPTIONS = {
    "torch": (
        "2.11.0",
        "Pi 4 Cortex-A72: a release known to run (docs/hardware.md, Raspberry Pi 4B)",
    ),
}
#: PyTorch's CPU-only wheel index (pytorch.org/get-started/locally: Linux, Pip, CPU).
TORCH_CPU_INDEX = "https://download.pytorch.org/whl/cpu"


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


def pip_installs(path: Path) -> list[list[str]]:
    """Each ``pip install`` command of a Dockerfile as tokens (continuation lines joined)."""
    lines = [line for line in path.read_text().splitlines() if not line.lstrip().startswith("#")]
    text = "\n".join(lines).replace("\\\n", " ")
    return [shlex.split(m.group(0)) for m in re.finditer(r"\bpip3? install[^&;|\n]*", text)]


def test_lock_pins_every_top_level_requirement():
    pins = lock_pins()
    checked = 0
    for line in (ROOT / "requirements.in").read_text().splitlines():
        line = line.split("#")[0].strip()
        if not line:
            continue
        checked += 1
        assert line.count("==") == 1, f"requirements.in: {line!r} is not pinned as NAME==VERSION"
        name, version = line.split("==")
        name = re.sub(r"\[.*\]", "", name).lower().replace("_", "-")
        assert pins.get(name) == version, (
            f"{name}: requirements.in {version} vs lock {pins.get(name)}"
        )
    assert checked and pins, "requirements.in or requirements.lock pins nothing"


def test_rig_image_pins_match_lock():
    pins = lock_pins()
    rig = dockerfile_pins(RIG)
    assert {"smbus2", "pyserial", "odrive", "imufusion", "torch"} <= set(rig)
    for name, version in rig.items():
        if name in RIG_EXCEPTIONS:
            expected, reason = RIG_EXCEPTIONS[name]
            assert version == expected, (
                f"{name}: rig image pins {version}, the exception is for {expected} ({reason}): "
                "check the reason holds for the new version, then update RIG_EXCEPTIONS"
            )
            assert pins.get(name) != version, f"{name}: lock pins {version} too: drop the exception"
            continue
        assert name in pins, f"rig image pins {name} which requirements.lock lacks"
        assert pins[name] == version, f"{name}: rig {version} != lock {pins[name]}"


def test_rig_torch_is_not_a_known_bad_release_for_the_pi():
    rig = dockerfile_pins(RIG)
    bad = {"2.0.0", "2.4.0", "2.6.0", "2.10.0"}
    assert rig["torch"] not in bad


def test_rig_torch_comes_from_the_cpu_only_index():
    """From PyPI, torch 2.11 on aarch64 is the CUDA 13 build (and pulls the CUDA wheels)."""
    installs = [cmd for cmd in pip_installs(RIG) if any(t.startswith("torch==") for t in cmd)]
    assert len(installs) == 1, f"torch installed by {len(installs)} pip commands: {installs}"
    cmd = installs[0]
    indexes = [b for a, b in itertools.pairwise(cmd) if a in ("--index-url", "-i")]
    indexes += [t.split("=", 1)[1] for t in cmd if t.startswith("--index-url=")]
    assert indexes == [TORCH_CPU_INDEX], (
        f"torch's pip install must use --index-url {TORCH_CPU_INDEX}"
    )
    others = [t for t in cmd if t.startswith(("--extra-index-url", "--find-links", "-f"))]
    assert not others, f"torch's pip install may reach other indexes: {others}"
    pinned = {t.split("==")[0] for t in cmd if "==" in t}
    assert pinned == {"torch"}, f"only torch comes from PyTorch's index, not {pinned - {'torch'}}"
    assert not re.search(r"PIP_(EXTRA_)?INDEX_URL|PIP_FIND_LINKS", RIG.read_text())


def test_sim_image_installs_the_lock():
    text = (ROOT / "docker" / "sim.Dockerfile").read_text()
    assert "-r requirements.lock" in text
    assert "scripts/setup.sh" in text
    # Any explicit pin in the sim image must agree with the lock too.
    pins = lock_pins()
    for name, version in dockerfile_pins(ROOT / "docker" / "sim.Dockerfile").items():
        assert pins.get(name) == version, f"{name}: sim image {version} != lock {pins.get(name)}"
