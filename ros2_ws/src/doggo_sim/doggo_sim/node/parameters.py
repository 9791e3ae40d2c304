"""``sim_node``'s ROS parameters (:class:`SimNodeConfig`, declared with
:mod:`doggo_policy.node_params`) and the bench change a ``ros2 param set`` may make
(:func:`bench_change`).

The defaults of the bench and noise parameters are those of ``evaluate``'s EG run
(:data:`EVALUATE_DEFAULTS`), so that the node reproduces ``evaluate --groups EG``.  Each
parameter's own check runs at start and, for the writable ones, on every set; the bench
parameters are also checked together, as the profile they make (:func:`bench_change`: an
amplitude beyond the stroke limit, say), before a change is applied.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rclpy.parameter import Parameter

from bench_driver.profiles import DEFAULT_AMPLITUDE_M, MODES, ProfileConfig
from doggo_policy import node_params as np_
from doggo_policy.node_params import param
from doggo_sim.experiments.runner import RunSpec
from doggo_sim.physics.engine import ENGINES

#: The ``evaluate`` run the node reproduces; its settings are the node's defaults.
EVALUATE_DEFAULTS = RunSpec(100.0, 90.0, "EG", 0, 30.0)
#: Parameters of the bench profile that may change while running, by ProfileConfig field.
BENCH_PARAMETERS = {
    "disturbance": "mode",
    "delta_deg_s": "delta_deg_s",
    "epsilon_deg": "epsilon_deg",
    "amplitude_m": "amplitude_m",
    "noise_m": "noise_m",
}


@dataclass(frozen=True)
class SimNodeConfig:
    """The node's parameters (see :mod:`doggo_sim.node.sim_node`)."""

    delta_deg_s: float = param(
        EVALUATE_DEFAULTS.delta_deg_s, "bench phase rate delta", unit="deg/s", read_only=False
    )
    epsilon_deg: float = param(
        EVALUATE_DEFAULTS.epsilon_deg, "bench phase interval epsilon", unit="deg", read_only=False
    )
    disturbance: str = param(
        EVALUATE_DEFAULTS.disturbance,
        "bench profile mode: " + ", ".join(MODES),
        read_only=False,
        check=np_.one_of(*MODES),
    )
    amplitude_m: float = param(
        DEFAULT_AMPLITUDE_M,
        "bench stroke amplitude (<= the stroke limit)",
        unit="m",
        read_only=False,
    )
    noise_m: float = param(0.0, "random-mode stroke noise", unit="m", read_only=False)
    seed: int = param(EVALUATE_DEFAULTS.seed, "seed of the env (disturbance, noise)")
    obs_noise: float = param(
        EVALUATE_DEFAULTS.obs_noise,
        "multiplicative observation noise",
        read_only=False,
        check=np_.non_negative,
    )
    action_noise: float = param(
        EVALUATE_DEFAULTS.action_noise,
        "additive action noise",
        read_only=False,
        check=np_.non_negative,
    )
    lockstep: bool = param(
        True, "step when the observation's command arrives (else real time)", read_only=False
    )
    lockstep_timeout_s: float = param(
        1.0,
        "lockstep: wall time to wait for the command before stepping with the previous one",
        unit="s",
        read_only=False,
        check=np_.positive,
    )
    real_time_factor: float = param(
        1.0,
        "real time: sim speed over wall-clock speed (0: as fast as possible)",
        read_only=False,
        check=np_.non_negative,
    )
    duration_s: float = param(
        0.0, "sim time to run (0: until stopped)", unit="s", read_only=False, check=np_.non_negative
    )
    episode_seconds: float = param(
        0.0, "episode length (0: no truncation)", unit="s", check=np_.non_negative
    )
    startup_timeout_s: float = param(
        10.0,
        "longest wall-time wait for the controller at start",
        unit="s",
        read_only=False,
        check=np_.non_negative,
    )
    start_delay_s: float = param(
        0.0,
        "wall-time wait after the controller matched (a recorder matches it too)",
        unit="s",
        check=np_.non_negative,
    )
    wait_for_nodes: tuple[str, ...] = param(
        (), "nodes that must subscribe a sim topic before the start", ros_type="string_array"
    )
    diagnostics_period_s: float = param(
        1.0,
        "wall-time period of /diagnostics",
        unit="s",
        read_only=False,
        check=np_.positive,
    )
    summary_json: str = param("", "file the run's summary is written to (empty: none)")
    engine: str = param(
        EVALUATE_DEFAULTS.engine,
        "physics engine: " + ", ".join(ENGINES),
        check=np_.one_of(*ENGINES),
    )
    sim_params: str = param(
        "",
        "identify's sim_params.yaml: the plant's trunk mass, motors, feet, IMU mount and "
        "delay (empty: the sim's own model)",
    )
    executor: str = np_.executor_param()


def bench_change(params: Sequence[Parameter], profile_cfg: ProfileConfig) -> ProfileConfig | None:
    """The running profile ``profile_cfg`` with the bench parameters among ``params``,
    validated as a whole (ValueError / TypeError with the reason); None: no bench parameter."""
    changes = {BENCH_PARAMETERS[p.name]: p.value for p in params if p.name in BENCH_PARAMETERS}
    if not changes:
        return None
    for field in ("delta_deg_s", "epsilon_deg", "amplitude_m", "noise_m"):
        value = changes.get(field)
        if isinstance(value, int) and not isinstance(value, bool):
            changes[field] = float(value)
    return profile_cfg.with_updates(**changes)
