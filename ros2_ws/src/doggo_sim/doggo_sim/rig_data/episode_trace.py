"""An ``evaluate`` run (a :class:`~doggo_sim.experiments.evaluate.RunSpec`) recorded as a
:class:`Trace`, so that a bag of it can be checked against what the evaluation reports.

The run is ``evaluate.run_one``'s: the same env (``spec_env``), controller and episode loop
(``rollout.run_episode``), with an ``on_step`` hook that reads the world after every step.  The
trunk orientation is the world's (the env's tilts are of it, not of the noisy observation).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from doggo_policy import contract
from doggo_sim.experiments.evaluate import RunSpec, _controller, spec_env
from doggo_sim.learning.rollout import run_episode
from doggo_sim.rig_data.trace import Trace


def episode_trace(spec: RunSpec) -> Trace:
    """Run ``spec`` as ``evaluate`` does and return every step's state as a trace."""
    inner = _controller(spec)
    rows: list[dict[str, Any]] = []

    def controller(obs: np.ndarray) -> np.ndarray:
        targets = inner(obs) if inner is not None else contract.nominal_array()
        if rows and "command" not in rows[-1]:
            rows[-1]["command"] = targets
        return targets

    env = spec_env(spec)

    def on_step(info: dict[str, Any]) -> None:
        w = env.world
        q, dq, tau = w.joint_states()
        rows.append({"t": info["time_s"], "trunk_quat": w.trunk_pose()[1],
                     "bench_quat": w.platform_orientation(), "strokes": w.bench_strokes(),
                     "q": q, "dq": dq, "tau": tau})  # fmt: skip

    try:
        run_episode(env, controller, spec.seed, on_step=on_step)
    finally:
        env.close()
    rows[-1].setdefault("command", contract.nominal_array())
    settings = {"delta_deg_s": str(spec.delta_deg_s), "epsilon_deg": str(spec.epsilon_deg)}
    return Trace.from_rows(rows, settings)
