"""Joint tracking, safe holds and /diagnostics faults of a bag."""

from __future__ import annotations

from typing import Any

import numpy as np

from doggo_policy import contract
from doggo_sim.rig_data.bag_reader import BagData

#: The balance node's /diagnostics status name (``balance_node.NODE_NAME + ": policy"``).
BALANCE_STATUS = "balance: policy"
WARN_LEVEL = 1


def tracking(bag: BagData, window: tuple[float, float]) -> dict[str, Any] | None:
    """RMS of measured minus commanded position per joint [rad] (None without both topics).

    Each /joint_states sample is compared with the last /joint_commands received strictly
    before it (the target the joint was running to), so the figure includes the cascade's lag.
    """
    js, cmd = bag.get("joint_states"), bag.get("joint_commands")
    if js is None or cmd is None or len(js) == 0 or len(cmd) == 0:
        return None
    sel = (js.t >= window[0]) & (js.t <= window[1]) & (js.t > cmd.t[0])
    idx = np.searchsorted(cmd.t, js.t[sel], side="left") - 1
    err = js.values[sel] - cmd.values[idx]
    if err.size == 0:
        return None
    rms = np.sqrt(np.nanmean(err**2, axis=0))
    return {
        "rms_rad": dict(zip(contract.JOINT_NAMES, map(float, rms), strict=True)),
        "rms_all_rad": float(np.sqrt(np.nanmean(err**2))),
        "max_abs_rad": float(np.nanmax(np.abs(err))),
        "samples": int(err.shape[0]),
    }


def hold_commands(bag: BagData, window: tuple[float, float]) -> dict[str, Any]:
    """Commands that are the nominal pose (what safe hold sends) and entries into them."""
    cmd = bag.get("joint_commands")
    if cmd is None or len(cmd) == 0:
        return {"commands": 0, "nominal_commands": 0, "entries": 0}
    sel = (cmd.t >= window[0]) & (cmd.t <= window[1])
    nominal = np.all(np.abs(cmd.values[sel] - contract.nominal_array()) < 1e-9, axis=1)
    entries = int(np.count_nonzero(nominal[1:] & ~nominal[:-1]))
    return {
        "commands": int(sel.sum()),
        "nominal_commands": int(nominal.sum()),
        "entries": entries,
    }


def diagnostics_report(bag: BagData) -> dict[str, Any]:
    """WARN / ERROR statuses (grouped by name and message) and the balance node's hold count."""
    faults: dict[tuple[str, int, str], dict[str, Any]] = {}
    entries = [int(d.values["hold_entries"]) for d in bag.diagnostics
               if d.name == BALANCE_STATUS and d.values.get("hold_entries", "").isdigit()]  # fmt: skip
    for d in bag.diagnostics:
        if d.level < WARN_LEVEL:
            continue
        f = faults.setdefault(
            (d.name, d.level, d.message),
            {"name": d.name, "level": d.level, "message": d.message, "count": 0, "first_s": d.t},
        )
        f["count"] += 1
    return {
        "statuses": len(bag.diagnostics),
        "faults": sorted(faults.values(), key=lambda f: f["first_s"]),
        "safe_hold_entries": (entries[-1] - entries[0]) if entries else None,
        "hold_entries_total": entries[-1] if entries else None,
    }


def bag_settings(bag: BagData) -> dict[str, str]:
    """Values of the last status that reports a bench condition (``delta_deg_s``)."""
    for d in reversed(bag.diagnostics):
        if "delta_deg_s" in d.values and "epsilon_deg" in d.values:
            return dict(d.values)
    return {}
