"""``rig_table4``: the paper's Table 4 measured on the emulated rig.

``ros2 run doggo_sim rig_table4 --json out.json [--policy PATH] [--conditions real10,real20]
[--log-dir DIR]``

For each named condition it runs the rig's hardware path twice in real time, as the
paper's real-world experiment ran the real robot: ``emulated_rig --condition NAME`` (the
unchanged ``imu_node``, ``odrive_node`` and ``bench_node`` on emulated devices) with

* EG: the ``balance`` node (timer mode, 100 Hz, the policy file);
* CG: the joints held at the stand pose (this process publishes the nominal pose on
  ``/joint_commands`` at 100 Hz, as an uncontrolled robot's motors hold it);

and records ``/imu/data`` (the robot's tilt) and ``/bench/imu`` (the bench's, Gyro B) over one
motor period after a 2 s warm-up.  Output: min / mean / max theta_z per group (PF is the
bench's), eta_PF and eta_CG, as ``report --rig-table4 FILE`` reads them.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from doggo_policy import contract
from doggo_policy.metrics import eta_percent, tilt_from_quaternion
from doggo_policy.ros_util import CONTROL_QOS
from doggo_sim import cli
from doggo_sim.experiments.conditions import NAMED_CONDITIONS, parse_conditions

WARMUP_S = 2.0  #: level bench, then the bench node's 1 s fade-in


def executable(pkg: str, exe: str) -> str:
    """Path of an installed executable (what ``ros2 run PKG EXE`` starts)."""
    from ament_index_python.packages import get_package_prefix

    return str(Path(get_package_prefix(pkg)) / "lib" / pkg / exe)


class TiltRecorder(Node):
    """Robot and bench tilts [deg] by wall time; optionally holds the stand pose."""

    def __init__(self, hold: bool) -> None:
        super().__init__("rig_table4")
        self.robot: list[tuple[float, float]] = []
        self.bench: list[tuple[float, float]] = []
        self.create_subscription(Imu, contract.topic("imu"), self._robot, CONTROL_QOS)
        self.create_subscription(Imu, contract.topic("bench_imu"), self._bench, CONTROL_QOS)
        if hold:
            self._pub = self.create_publisher(JointState, contract.topic("joint_commands"), 10)
            self.create_timer(contract.CONTROL_PERIOD_S, self._hold)

    @staticmethod
    def _tilt(msg: Imu) -> float:
        o = msg.orientation
        return math.degrees(tilt_from_quaternion((o.x, o.y, o.z, o.w)))

    def _robot(self, msg: Imu) -> None:
        self.robot.append((time.monotonic(), self._tilt(msg)))

    def _bench(self, msg: Imu) -> None:
        self.bench.append((time.monotonic(), self._tilt(msg)))

    def _hold(self) -> None:
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(contract.JOINT_NAMES)
        msg.position = list(contract.NOMINAL_POSITIONS)
        self._pub.publish(msg)


def _stats(samples: list[tuple[float, float]], t0: float) -> dict[str, float | int]:
    vals = [v for t, v in samples if t >= t0]
    if not vals:
        raise RuntimeError("no samples after the warm-up: did the rig come up?")
    return {"min": min(vals), "mean": sum(vals) / len(vals), "max": max(vals), "n": len(vals)}


def run_one(name: str, group: str, policy: str | None, log_dir: Path) -> dict:
    """One real-time rig run of a group at a named condition; tilt statistics."""
    cond = NAMED_CONDITIONS[name]
    seconds = 360.0 / cond.delta_deg_s + WARMUP_S
    node = TiltRecorder(hold=group == "CG")
    stop = threading.Event()
    spin = threading.Thread(target=lambda: _spin(node, stop), daemon=True)
    spin.start()
    procs = []
    try:
        if group == "EG":
            args = ["--ros-args", "-p", "lockstep:=false"]
            args += ["-p", f"policy:={policy}"] if policy else []
            procs.append(_start(executable("doggo_policy", "balance"), args, log_dir / "balance"))
            time.sleep(2.0)  # balance loads torch
        rig = [f"--duration-s={seconds}", f"--condition={name}"]
        rig += [] if group == "EG" else ["--interlock=devices"]  # CG: no balance node
        plant = _start(executable("doggo_sim", "emulated_rig"), rig, log_dir / f"rig_{group}")
        procs.append(plant)
        if plant.wait(timeout=seconds + 90.0) != 0:
            raise RuntimeError(f"emulated_rig failed: see {log_dir}/rig_{group}.log")
    finally:
        for p in reversed(procs):
            _stop(p)
        stop.set()
        spin.join(2.0)
        node.destroy_node()
    # The bench streams for ``seconds`` before the rig exits: keep the last motor period.
    t_end = max(t for t, _ in node.bench)
    t0 = t_end - (seconds - WARMUP_S)
    return {"robot": _stats(node.robot, t0), "bench": _stats(node.bench, t0)}


def _spin(node: Node, stop: threading.Event) -> None:
    while not stop.is_set() and rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.05)


def _start(exe: str, args: list[str], log: Path) -> subprocess.Popen:
    log.parent.mkdir(parents=True, exist_ok=True)
    out = log.with_suffix(".log").open("w")
    return subprocess.Popen([exe, *args], stdout=out, stderr=subprocess.STDOUT)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def table(runs: dict[str, dict[str, dict]]) -> list[dict]:
    """Table 4 rows (PF from the CG run's bench) with eta_PF and eta_CG of EG."""
    rows = []
    for name, by in runs.items():
        pf, cg, eg = by["CG"]["bench"], by["CG"]["robot"], by["EG"]["robot"]
        eg_pf = by["EG"]["bench"]["mean"]
        for group, s in (("PF", pf), ("CG", cg), ("EG", eg)):
            row = {"condition": name, "group": group, "min_tilt_deg": s["min"]}
            row |= {"mean_tilt_deg": s["mean"], "max_tilt_deg": s["max"], "samples": s["n"]}
            row["eta_PF"] = eta_percent(eg_pf, eg["mean"]) if group == "EG" else None
            row["eta_CG"] = eta_percent(cg["mean"], eg["mean"]) if group == "EG" else None
            rows.append(row)
    return rows


def parser() -> argparse.ArgumentParser:
    """The ``rig_table4`` command's flags (:mod:`doggo_sim.cli`'s convention)."""
    ap = argparse.ArgumentParser(prog="rig_table4", description=__doc__.split("\n\n")[0])
    cli.add_json(ap, required=True)
    cli.add_policy(ap)
    cli.add_conditions(ap, default="real10,real20")
    ap.add_argument(
        "--log-dir", type=Path, default=Path("rig_table4_logs"), help="the nodes' log files"
    )
    return ap


def named_conditions(text: str) -> list[str]:
    """The names of ``--conditions`` (ValueError unless every one is a named condition)."""
    conds = parse_conditions(text)
    unnamed = [f"{c.delta_deg_s:g}:{c.epsilon_deg:g}" for c in conds if c.name is None]
    if unnamed:
        raise ValueError(
            f"the rig runs the named conditions only ({', '.join(NAMED_CONDITIONS)}), "
            f"not {', '.join(unnamed)}"
        )
    return [c.name for c in conds]  # type: ignore[misc]  # no None: checked above


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``rig_table4``."""
    args = parser().parse_args(argv)
    try:
        names = named_conditions(args.conditions)
    except ValueError as exc:
        print(f"rig_table4: error: {exc}", file=sys.stderr)
        return 2
    rclpy.init()
    try:
        runs = {n: {g: run_one(n, g, args.policy, args.log_dir / n) for g in ("CG", "EG")}
                for n in names}  # fmt: skip
    except RuntimeError as exc:
        print(f"rig_table4: error: {exc}", file=sys.stderr)
        return 1
    finally:
        rclpy.try_shutdown()
    rows = table(runs)
    for r in rows:
        eta = (
            ""
            if r["eta_PF"] is None
            else f"  eta_PF {r['eta_PF']:.1f} %, eta_CG {r['eta_CG']:.1f} %"
        )
        print(f"{r['condition']} {r['group']}: {r['min_tilt_deg']:.2f} / {r['mean_tilt_deg']:.2f}"
              f" / {r['max_tilt_deg']:.2f} deg{eta}")  # fmt: skip
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
