"""Benchmark of the simulated closed loop over DDS (prints figures; not a test).

    . scripts/env.sh && python bench/bench_lockstep.py [--seconds 30] [--rt-seconds 10]
                                                       [--policy FILE] [--full-graph]

1. Lockstep: ``sim_node`` (lockstep, ``duration_s``) + ``balance`` (lockstep, use_sim_time) as
   processes from the install space; figure: control periods per second of wall time (target
   >= 300/s), plus the round trip obs -> command per period.
2. Real time (``sim_node lockstep:=false``, real_time_factor 1): latency from publishing a
   /joint_states stamped t to the arrival, at the sim, of the /joint_commands stamped t
   (balance in lockstep mode answers every /joint_states with its stamp): p50 / p99 / max.
   This is one DDS hop more than "stamp -> command publish", i.e. an upper bound of it.

``--full-graph`` adds ``tilt_monitor`` and ``record`` (the load of the main job and the tests).
Without ``--policy`` it uses the bundled policy, or a small random actor if none is bundled
(inference cost of a 256x256 MLP either way).  Run ``scripts/setup.sh`` first.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "ros2_ws" / "install"


def executable(pkg: str, exe: str) -> str:
    """``install/PKG/lib/PKG/EXE`` (what ``ros2 run PKG EXE`` starts)."""
    path = INSTALL / pkg / "lib" / pkg / exe
    if not path.exists():
        sys.exit(f"{path} missing: run scripts/setup.sh")
    return str(path)


def start(pkg: str, exe: str, params: dict[str, object], log: Path) -> subprocess.Popen:
    """Start one node with ``-p`` parameters; output to ``log``."""
    args = [executable(pkg, exe), "--ros-args"]
    for k, v in params.items():
        value = str(v).lower() if isinstance(v, bool) else str(v)
        args += ["-p", f"{k}:={value}"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(args, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen) -> None:
    """SIGINT, then SIGKILL after 10 s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def policy_file_path(arg: str | None, work: Path) -> str:
    """The policy to run: ``arg``, the bundled one, or a small random actor."""
    from doggo_policy import policy_file

    if arg:
        return arg
    bundled = policy_file.bundled_policy_path()
    if bundled.is_file():
        return str(bundled)
    import torch

    torch.manual_seed(0)
    actor = policy_file.DeterministicActor()
    with torch.no_grad():
        for p in actor.parameters():
            p.normal_(0.0, 0.02)
    path = work / "bench_policy.pt"
    policy_file.save_policy(actor, path, {"bench": "small random weights"})
    print(f"(no bundled policy: using a random 256x256 actor {path})")
    return str(path)


def run_loop(
    work: Path, policy: str, seconds: float, lockstep: bool, full_graph: bool
) -> dict[str, object]:
    """One sim_node run with its controller; returns sim_node's summary JSON."""
    tag = "lockstep" if lockstep else "realtime"
    summary = work / f"sim_{tag}.json"
    others = [
        start(
            "doggo_policy",
            "balance",
            {"policy": policy, "lockstep": True, "use_sim_time": True, "recover_periods": 1},
            work / f"balance_{tag}.log",
        )
    ]
    waits = ["balance"]
    if full_graph:
        others.append(
            start(
                "doggo_policy",
                "tilt_monitor",
                {"summary_json": str(work / f"tm_{tag}.json")},
                work / f"tm_{tag}.log",
            )
        )
        others.append(
            start(
                "doggo_policy",
                "record",
                {"output": str(work / f"bag_{tag}"), "use_sim_time": True},
                work / f"record_{tag}.log",
            )
        )
        waits += ["tilt_monitor", "record"]
    sim = start(
        "doggo_sim",
        "sim_node",
        {
            "lockstep": lockstep,
            "duration_s": seconds,
            "real_time_factor": 1.0,
            "startup_timeout_s": 60.0,
            "wait_for_nodes": "[" + ",".join(waits) + "]",
            "summary_json": str(summary),
        },
        work / f"sim_{tag}.log",
    )
    try:
        rc = sim.wait(timeout=120 + 3 * seconds)
    except subprocess.TimeoutExpired:
        rc = -1
    finally:
        stop(sim)
        for p in others:
            stop(p)
    if rc != 0 or not summary.is_file():
        log = (work / f"sim_{tag}.log").read_text(errors="replace")[-2000:]
        sys.exit(f"sim_node ({tag}) failed rc={rc}:\n{log}")
    return json.loads(summary.read_text())


def main() -> int:
    """Run both measurements and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="lockstep run, sim time [s]")
    ap.add_argument("--rt-seconds", type=float, default=10.0, help="real-time run [s]")
    ap.add_argument("--policy", help="policy file (default: bundled, else random)")
    ap.add_argument("--full-graph", action="store_true", help="add tilt_monitor and record")
    args = ap.parse_args()
    from domain_coordinator import domain_id

    with tempfile.TemporaryDirectory(prefix="bench_lockstep_") as tmp, domain_id() as did:
        os.environ["ROS_DOMAIN_ID"] = str(did)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        work = Path(tmp)
        policy = policy_file_path(args.policy, work)
        graph = "sim_node + balance" + (" + tilt_monitor + record" if args.full_graph else "")
        print(f"graph: {graph}; {os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.2f}")
        t0 = time.monotonic()
        ls = run_loop(work, policy, args.seconds, True, args.full_graph)
        print(
            f"lockstep : {ls['periods']} periods in {ls['wall_s']:.2f} s wall = "
            f"{ls['periods_per_s']:.0f} periods/s (target >= 300); timeouts "
            f"{ls['lockstep_timeouts']}; round trip obs -> command p50 "
            f"{ls['cmd_latency_p50_ms']:.2f} ms, p99 {ls['cmd_latency_p99_ms']:.2f} ms"
        )
        rt = run_loop(work, policy, args.rt_seconds, False, args.full_graph)
        print(
            f"real time: {rt['latency_samples']} matched commands over {rt['periods']} periods; "
            f"/joint_states stamp -> /joint_commands (same stamp) at the sim: p50 "
            f"{rt['cmd_latency_p50_ms']:.2f} ms, p99 {rt['cmd_latency_p99_ms']:.2f} ms, max "
            f"{rt['cmd_latency_max_ms']:.2f} ms; overruns {rt['overruns']}"
        )
        print(f"({time.monotonic() - t0:.0f} s in all)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
