"""Fixtures shared by every test in the repository (top-level tests/ and package test/ dirs).

The one harness for node processes:

* :class:`NodeProcess`: one node (or offline tool) in its own process, what ``ros2 run PKG EXE``
  starts from the install space or ``python -m MODULE`` from the source tree; its stdout and
  stderr go to log files, so a test can read them while it runs and after it stopped.
* :class:`RosGraph`, the ``ros`` fixture: the test's own rclpy context, node and executor in the
  test's own ROS domain, plus the processes it started (stopped when the test ends).
"""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import pytest

REPO_ROOT = Path(__file__).resolve().parent
INSTALL = REPO_ROOT / "ros2_ws" / "install"
#: How much of a process's log a failure message shows.
LOG_TAIL = 3000


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A ROS_DOMAIN_ID of this test's own (exported to child processes too)."""
    from domain_coordinator import domain_id

    with domain_id() as did:
        monkeypatch.setenv("ROS_DOMAIN_ID", str(did))
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        yield int(did)


def install_executable(package: str, executable: str) -> Path:
    """Path of ``install/PKG/lib/PKG/EXE`` (what ``ros2 run PKG EXE`` starts)."""
    path = INSTALL / package / "lib" / package / executable
    if not path.exists():
        pytest.fail(f"{path} missing: run scripts/setup.sh to build the workspace")
    return path


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT


def child_env() -> dict[str, str]:
    """Environment for child processes started from the install space."""
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


@pytest.fixture
def make_random_policy(tmp_path: Path) -> Callable[..., tuple[Path, Any]]:
    """``make(seed, weight_std, name, note)``: a DeterministicActor (64, 64) with N(0, std)
    weights exported to ``tmp_path / name`` with training config ``{"test": note}``; returns
    (path, actor)."""

    def make(seed: int, weight_std: float, name: str, note: str) -> tuple[Path, Any]:
        import torch

        from doggo_policy import policy_file

        torch.manual_seed(seed)
        actor = policy_file.DeterministicActor(hidden=(64, 64))
        with torch.no_grad():
            for p in actor.parameters():
                p.normal_(0.0, weight_std)
        path = tmp_path / name
        policy_file.save_policy(actor, path, {"test": note})
        return path, actor

    return make


def _source_root(package: str) -> Path | None:
    """The directory holding the importable ``package`` (its source tree under a symlink install)."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations))).resolve().parent


def module_env(module: str) -> dict[str, str]:
    """:func:`child_env` with the sources of ``module``'s package and of the contract package
    (``doggo_policy``) first on PYTHONPATH: ``python -m MODULE`` runs the code under test."""
    env = child_env()
    roots = [_source_root(p) for p in dict.fromkeys((module.split(".")[0], "doggo_policy"))]
    paths = [str(r) for r in roots if r is not None] + [env.get("PYTHONPATH", "")]
    env["PYTHONPATH"] = os.pathsep.join(p for p in paths if p)
    return env


def ros_param_text(value: object) -> str:
    """A value as ``-p NAME:=TEXT`` wants it (bools lower-case, sequences as YAML lists)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list | tuple):
        return "[" + ",".join(ros_param_text(v) for v in value) + "]"
    return str(value)


def ros_args(params: Mapping[str, object]) -> list[str]:
    """``--ros-args -p NAME:=VALUE ...`` for ``params`` (nothing when there are none)."""
    args = ["--ros-args"] if params else []
    for name, value in params.items():
        args += ["-p", f"{name}:={ros_param_text(value)}"]
    return args


class ProcessExit(NamedTuple):
    """How a :class:`NodeProcess` ended."""

    returncode: int
    stdout: str
    stderr: str


class NodeProcess:
    """One process of a test; its stdout and stderr go to ``NAME.out`` / ``NAME.err`` in
    ``log_dir`` (``NAME_2`` ... when the name was taken)."""

    def __init__(
        self, argv: Sequence[str], name: str, log_dir: Path, env: Mapping[str, str] | None = None
    ) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        stem, n = name, 1
        while (log_dir / f"{stem}.err").exists():
            n += 1
            stem = f"{name}_{n}"
        self.name = stem
        self.argv = list(argv)
        self.stdout_path = log_dir / f"{stem}.out"
        self.stderr_path = log_dir / f"{stem}.err"
        self.stopped = False  # stop() was called: the test no longer expects it to run
        with self.stdout_path.open("w") as out, self.stderr_path.open("w") as err:
            self.proc = subprocess.Popen(
                self.argv,
                env=dict(env) if env is not None else child_env(),
                stdout=out,
                stderr=err,
                cwd=log_dir,
            )

    @classmethod
    def installed(
        cls, package: str, executable: str, args: Sequence[str], log_dir: Path
    ) -> NodeProcess:
        """``ros2 run PACKAGE EXECUTABLE ARGS``: the install space's executable."""
        exe = install_executable(package, executable)
        return cls([str(exe), *args], executable, log_dir)

    @classmethod
    def module(cls, module: str, args: Sequence[str], log_dir: Path) -> NodeProcess:
        """``python -m MODULE ARGS`` on the source tree (:func:`module_env`)."""
        argv = [sys.executable, "-m", module, *args]
        return cls(argv, module.rsplit(".", 1)[-1], log_dir, module_env(module))

    @property
    def running(self) -> bool:
        return self.proc.poll() is None

    def stdout(self) -> str:
        return self.stdout_path.read_text(errors="replace")

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def log(self) -> str:
        """Everything it printed so far: stderr (where ROS logs go), then stdout."""
        return self.stderr() + self.stdout()

    def tail(self, chars: int = LOG_TAIL) -> str:
        """A heading with the exit status and the end of :meth:`log`, for failure messages."""
        status = "running" if self.running else f"exit {self.proc.returncode}"
        return f"--- {self.name} ({status}):\n{self.log()[-chars:]}"

    def wait(self, timeout: float) -> int:
        """Its exit code; fails the test (with the log) if it runs past ``timeout`` seconds."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            pytest.fail(f"{self.name} still running after {timeout} s\n{self.tail()}")

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> ProcessExit:
        """Send ``sig`` (if it still runs), wait, SIGKILL after ``timeout``; how it ended."""
        self.stopped = True
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return ProcessExit(self.proc.returncode, self.stdout(), self.stderr())


class RosGraph:
    """The test's rclpy context, node and executor in its ROS domain, and the node processes
    and in-process nodes the test added (stopped / destroyed by :meth:`close`)."""

    def __init__(self, domain: int, log_dir: Path, node_name: str = "test_harness") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.log_dir = log_dir
        self.processes: list[NodeProcess] = []
        self._nodes: list[Any] = []
        self._clients: dict[tuple[type, str], Any] = {}

    def start(self, target: str, executable: str | None = None, *args: str, **params: object):
        """Start a node process with ROS parameters ``params``; returns its :class:`NodeProcess`.

        ``start(PKG, EXE, *ARGS, **params)`` runs what ``ros2 run PKG EXE ARGS --ros-args -p
        ...`` runs (the install space); ``start(MODULE, **params)`` runs ``python -m MODULE
        --ros-args -p ...`` on the source tree (the packages' own tests).
        """
        if executable is None:
            proc = NodeProcess.module(target, ros_args(params), self.log_dir)
        else:
            proc = NodeProcess.installed(
                target, executable, [*args, *ros_args(params)], self.log_dir
            )
        self.processes.append(proc)
        return proc

    def add(self, node: Any) -> Any:
        """Spin an in-process node (of :attr:`context`) with the test's node; destroyed at close."""
        self.executor.add_node(node)
        self._nodes.append(node)
        return node

    def logs(self) -> str:
        return "\n".join(p.tail(2000) for p in self.processes)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str = "") -> None:
        """Spin until ``predicate()``; fail the test after ``timeout`` s, or as soon as a process
        the test has not stopped exits (with the logs)."""
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                pytest.fail(
                    f"timed out after {timeout} s waiting for {what or predicate}\n{self.logs()}"
                )
            for p in self.processes:
                if not p.stopped and not p.running:
                    pytest.fail(
                        f"{p.name} exited while waiting for {what or predicate}\n{p.tail()}"
                    )
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, client: Any, request: Any, timeout: float = 10.0) -> Any:
        """Call a service and spin until the answer comes."""
        self.spin_until(client.service_is_ready, timeout, f"service {client.srv_name}")
        future = client.call_async(request)
        self.spin_until(future.done, timeout, f"answer of {client.srv_name}")
        return future.result()

    def _client(self, srv_type: type, name: str) -> Any:
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        return self._clients[key]

    def set_parameters(self, node_name: str, **values: object) -> list[Any]:
        """What ``ros2 param set /NODE NAME VALUE`` does, over DDS: one SetParametersResult
        (``successful``, ``reason``) per value, typed as given (a float is a DOUBLE)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        client = self._client(SetParameters, f"/{node_name}/set_parameters")
        return list(self.call(client, request).results)

    def get_parameters(self, node_name: str, *names: str) -> list[object]:
        """What ``ros2 param get`` does, over DDS: the Python values of ``names``."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        client = self._client(GetParameters, f"/{node_name}/get_parameters")
        values = self.call(client, GetParameters.Request(names=list(names))).values
        return [parameter_value_to_python(v) for v in values]

    def assert_interface(self, interface: Any, timeout: float = 15.0) -> None:
        """The running node ``interface.name`` has exactly the topics and services of its
        :class:`doggo_policy.node_params.NodeInterface` (types included), besides what every
        rclpy node has.  An entry whose type is followed by a remark in parentheses is optional
        (created only in some modes); every other entry must be there."""
        name = interface.name.lstrip("/")
        groups = {
            "subscribes": self.node.get_subscriber_names_and_types_by_node,
            "publishes": self.node.get_publisher_names_and_types_by_node,
            "services": self.node.get_service_names_and_types_by_node,
        }

        def seen() -> dict[str, dict[str, str]]:
            try:
                return {
                    g: {t: types[0] for t, types in f(name, "/") if not _standard(g, t)}
                    for g, f in groups.items()
                }
            except (
                Exception
            ):  # the node is not in the graph yet (rclpy raises NodeNameNonExistentError)
                return {}

        def want(group: str) -> dict[str, tuple[str, bool]]:
            return {t: (v.split()[0], " " in v) for t, v in getattr(interface, group).items()}

        def matches() -> bool:
            now = seen()
            if not now:
                return False
            for g in groups:
                expected = want(g)
                extra = {t: ty for t, ty in now[g].items() if expected.get(t, ("",))[0] != ty}
                missing = [
                    t
                    for t, (_, opt) in expected.items()
                    if not (opt or t in now[g] or _standard(g, t))
                ]
                if extra or missing:
                    return False
            return True

        end = time.monotonic() + timeout
        while not matches():
            if time.monotonic() > end:
                pytest.fail(
                    f"{name}'s graph differs from its INTERFACE: seen {seen()}, "
                    f"declared { {g: want(g) for g in groups} }"
                )
            self.spin_for(0.2)

    def close(self) -> None:
        for p in self.processes:
            p.stop(timeout=5.0)
        self.executor.shutdown()
        for n in self._nodes:
            n.destroy_node()
        self.node.destroy_node()
        self.context.try_shutdown()


#: Topics and services every rclpy node has, whatever its interface.
_STANDARD_SERVICES = (
    "describe_parameters",
    "get_parameter_types",
    "get_parameters",
    "list_parameters",
    "set_parameters",
    "set_parameters_atomically",
    "get_type_description",
)


def _standard(group: str, name: str) -> bool:
    if group == "services":
        return name.rsplit("/", 1)[-1] in _STANDARD_SERVICES
    if group == "subscribes" and name == "/clock":  # rclpy's TimeSource under use_sim_time
        return True
    return name in ("/rosout", "/parameter_events")


@pytest.fixture
def ros(ros_domain: int, tmp_path: Path) -> Iterator[RosGraph]:
    """A :class:`RosGraph` in the test's ROS domain, logs in ``tmp_path``."""
    graph = RosGraph(ros_domain, tmp_path)
    try:
        yield graph
    finally:
        graph.close()
