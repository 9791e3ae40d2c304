"""``sim_node``'s ROS parameters: their defaults (:class:`SimNodeConfig`), their checks at start
and what a change while running may set (:func:`parse_change`).

The defaults of the bench and noise parameters are those of ``evaluate``'s EG run
(:data:`EVALUATE_DEFAULTS`), so that the node reproduces ``evaluate --groups EG``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.parameter import Parameter

from bench_driver.profiles import DEFAULT_AMPLITUDE_M, ProfileConfig, validate
from doggo_sim.experiments.runner import RunSpec

#: The ``evaluate`` run the node reproduces; its settings are the node's defaults.
EVALUATE_DEFAULTS = RunSpec(100.0, 90.0, "EG", 0, 30.0)
#: Parameters of the bench profile that may change while running.
BENCH_PARAMETERS = ("disturbance", "delta_deg_s", "epsilon_deg", "amplitude_m", "noise_m")
#: Parameters fixed at start.
READ_ONLY = frozenset(
    {"seed", "episode_seconds", "start_delay_s", "wait_for_nodes", "summary_json", "engine"}
)
#: Parameters of a fixed ROS type; every other one takes any type and is checked here.
STATICALLY_TYPED = frozenset({"lockstep", "wait_for_nodes"})
_POSITIVE = ("lockstep_timeout_s", "diagnostics_period_s")
_NON_NEGATIVE = ("real_time_factor", "duration_s", "obs_noise", "action_noise", "startup_timeout_s")


@dataclass(frozen=True)
class SimNodeConfig:
    """The node's parameters (see :mod:`doggo_sim.node.sim_node`), checked."""

    delta_deg_s: float = EVALUATE_DEFAULTS.delta_deg_s
    epsilon_deg: float = EVALUATE_DEFAULTS.epsilon_deg
    disturbance: str = EVALUATE_DEFAULTS.disturbance  #: profile mode (``sine``, ``off``, ...)
    amplitude_m: float = DEFAULT_AMPLITUDE_M
    noise_m: float = 0.0
    seed: int = EVALUATE_DEFAULTS.seed
    obs_noise: float = EVALUATE_DEFAULTS.obs_noise
    action_noise: float = EVALUATE_DEFAULTS.action_noise
    lockstep: bool = True
    lockstep_timeout_s: float = 1.0
    real_time_factor: float = 1.0
    duration_s: float = 0.0  #: sim time to run [s]; 0 = until stopped
    episode_seconds: float = 0.0  #: episode length [s]; 0 = no truncation
    startup_timeout_s: float = 10.0
    start_delay_s: float = 0.0
    wait_for_nodes: tuple[str, ...] = ()
    diagnostics_period_s: float = 1.0
    summary_json: str = ""
    engine: str = EVALUATE_DEFAULTS.engine  #: the physics engine (``pybullet``, ``mujoco``)


def descriptor(name: str) -> ParameterDescriptor:
    """The descriptor ``name`` is declared with (one object per parameter: rclpy writes into it)."""
    return ParameterDescriptor(
        dynamic_typing=name not in STATICALLY_TYPED, read_only=name in READ_ONLY
    )


def disturbance_mode(value: object) -> str:
    """Parameter value -> profile mode; ``true`` / ``false`` (launch files) mean sine / off."""
    if isinstance(value, bool):
        return "sine" if value else "off"
    text = str(value).strip().lower()
    if text in ("true", "false"):
        return "sine" if text == "true" else "off"
    return text


def number(name: str, value: object) -> float:
    """``value`` as a finite float; ``ValueError`` naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def positive(name: str, value: object) -> float:
    """:func:`number`, > 0."""
    v = number(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {v}")
    return v


def non_negative(name: str, value: object) -> float:
    """:func:`number`, >= 0."""
    v = number(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {v}")
    return v


def config_from_values(values: Mapping[str, Any]) -> SimNodeConfig:
    """The declared parameter values (by name) checked into a config; ``ValueError`` or
    ``TypeError`` on the first bad one.  The bench profile itself is checked by the env."""
    from doggo_sim.physics.engine import check_engine

    engine = check_engine(str(values["engine"]))
    seed = int(values["seed"])
    episode_s = float(values["episode_seconds"])
    if not (math.isfinite(episode_s) and episode_s >= 0.0):
        raise ValueError(f"episode_seconds must be >= 0, got {episode_s}")
    timing: dict[str, Any] = {"lockstep": bool(values["lockstep"])}
    for name in (
        "lockstep_timeout_s",
        "real_time_factor",
        "duration_s",
        "startup_timeout_s",
        "start_delay_s",
        "diagnostics_period_s",
    ):
        timing[name] = (positive if name in _POSITIVE else non_negative)(name, values[name])
    # Keyword arguments are evaluated in order: the checks run in the order written here.
    return SimNodeConfig(
        engine=engine,
        seed=seed,
        episode_seconds=episode_s,
        **timing,
        wait_for_nodes=tuple(str(n) for n in (values["wait_for_nodes"] or [])),
        summary_json=str(values["summary_json"]),
        delta_deg_s=float(values["delta_deg_s"]),
        epsilon_deg=float(values["epsilon_deg"]),
        disturbance=disturbance_mode(values["disturbance"]),
        amplitude_m=float(values["amplitude_m"]),
        noise_m=float(values["noise_m"]),
        obs_noise=non_negative("obs_noise", values["obs_noise"]),
        action_noise=non_negative("action_noise", values["action_noise"]),
    )


@dataclass(frozen=True)
class ParameterChange:
    """A checked change: new bench profile fields and the node's other settings, by name."""

    bench: dict[str, object]  #: ProfileConfig fields (``mode`` for ``disturbance``)
    other: dict[str, object]  #: SimNodeConfig fields
    profile: ProfileConfig | None = None  #: the validated new profile; None: bench unchanged

    def describe(self) -> str:
        """``name=value, ...`` of every change (empty when nothing that matters changed)."""
        return ", ".join(f"{k}={v}" for k, v in {**self.bench, **self.other}.items())

    def config_fields(self) -> dict[str, object]:
        """The change as SimNodeConfig fields."""
        bench = {("disturbance" if k == "mode" else k): v for k, v in self.bench.items()}
        return {**bench, **self.other}


def parse_change(params: Sequence[Parameter], profile_cfg: ProfileConfig) -> ParameterChange:
    """Check a parameter change as a whole against the running profile ``profile_cfg``;
    ``ValueError`` / ``TypeError`` on the first bad value.  Read-only ones never get here."""
    bench: dict[str, object] = {}
    other: dict[str, object] = {}
    for prm in params:
        name, value = prm.name, prm.value
        if name in BENCH_PARAMETERS:
            if name == "disturbance":
                bench["mode"] = disturbance_mode(value)
            else:
                bench[name] = number(name, value)
        elif name in _POSITIVE:
            other[name] = positive(name, value)
        elif name in _NON_NEGATIVE:
            other[name] = non_negative(name, value)
        elif name == "lockstep":
            if not isinstance(value, bool):
                raise ValueError(f"lockstep must be a bool, got {value!r}")
            other[name] = value
    profile = None
    if bench:
        profile = replace(profile_cfg, **bench)  # type: ignore[arg-type]  # each value checked above
        validate(profile)
    return ParameterChange(bench, other, profile)
