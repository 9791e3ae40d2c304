"""Fixtures of the doggo_policy tests: exported policy files, a test rclpy node, node processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import torch

from doggo_policy import policy_file

PKG_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def random_policy(tmp_path: Path) -> tuple[Path, policy_file.DeterministicActor]:
    """A DeterministicActor with random weights exported to tmp_path, and the actor itself."""
    torch.manual_seed(1234)
    actor = policy_file.DeterministicActor(hidden=(64, 64))
    with torch.no_grad():
        for p in actor.parameters():
            p.normal_(0.0, 0.3)
    path = tmp_path / "random_policy.pt"
    policy_file.save_policy(actor, path, {"test": "random weights"})
    return path, actor


class NodeProcess:
    """A node started as ``python -m MODULE --ros-args ...`` with stdout/stderr captured."""

    def __init__(self, module: str, params: dict[str, object], cwd: Path) -> None:
        args = [sys.executable, "-m", module, "--ros-args"]
        for k, v in params.items():
            value = str(v).lower() if isinstance(v, bool) else str(v)
            args += ["-p", f"{k}:={value}"]
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(PKG_ROOT), env.get("PYTHONPATH", "")])
        env["PYTHONUNBUFFERED"] = "1"
        self.proc = subprocess.Popen(
            args, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> tuple[int, str, str]:
        """Send ``sig``, wait, return (returncode, stdout, stderr)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
        return self.proc.returncode, out, err


class RosHarness:
    """An rclpy context + node of the test in the test's own ROS domain."""

    def __init__(self, domain: int, cwd: Path) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("test_harness", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.cwd = cwd
        self.processes: list[NodeProcess] = []

    def start(self, module: str, **params: object) -> NodeProcess:
        proc = NodeProcess(module, params, self.cwd)
        self.processes.append(proc)
        return proc

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str = "") -> None:
        """Spin until ``predicate()``; fail the test after ``timeout`` seconds."""
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                pytest.fail(f"timed out after {timeout} s waiting for {what or predicate}")
            for p in self.processes:
                if p.proc.poll() is not None:
                    rc, out, err = p.stop()
                    pytest.fail(f"node process exited rc={rc} while waiting for {what}:\n{err}")
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        for p in self.processes:
            p.stop(signal.SIGKILL if p.proc.poll() is None else signal.SIGINT, timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def ros(ros_domain: int, tmp_path: Path) -> Iterator[RosHarness]:
    harness = RosHarness(ros_domain, tmp_path)
    try:
        yield harness
    finally:
        harness.close()
