"""PNG figures of one analysed bag (matplotlib, Agg): tilts, joint tracking, latency."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from doggo_policy import contract
from doggo_sim.rig_data.bag_reader import BagData
from doggo_sim.rig_data.tilts import BagTilts
from doggo_sim.rig_data.timing import command_latency


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def tilt_figure(tilts: BagTilts, path: Path, title: str) -> Path:
    """Bench and trunk theta_z [deg] over time, the analysis window shaded."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for key, label in (("bench_imu", "bench (/bench/imu)"), ("imu", "robot (/imu/data)")):
        t, tilt = tilts.series[key]
        ax.plot(t, np.degrees(tilt), lw=0.8, label=label)
    ax.axvspan(*tilts.window, color="0.9", zorder=0, label="analysis window")
    ax.set_xlabel("time in bag [s]")
    ax.set_ylabel("theta_z [deg]")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def tracking_figure(bag: BagData, path: Path, title: str) -> Path | None:
    """Commanded and measured position of each joint [rad] over time (None without both)."""
    js, cmd = bag.get("joint_states"), bag.get("joint_commands")
    if js is None or cmd is None or len(js) == 0 or len(cmd) == 0:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(4, 2, figsize=(9, 7), sharex=True)
    for j, (ax, name) in enumerate(zip(axes.flat, contract.JOINT_NAMES, strict=True)):
        ax.plot(cmd.t, cmd.values[:, j], lw=0.7, label="command")
        ax.plot(js.t, js.values[:, j], lw=0.7, label="measured")
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time in bag [s]", fontsize=8)
    fig.suptitle(f"{title}: joint position [rad]", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def latency_figure(
    bag: BagData, window: tuple[float, float], path: Path, title: str
) -> Path | None:
    """Histogram of /joint_states -> /joint_commands latency [ms] (None without both)."""
    lat = command_latency(bag, window)
    if lat.size == 0:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.hist(lat * 1e3, bins=50)
    ax.axvline(contract.CONTROL_PERIOD_S * 1e3, color="k", ls="--", lw=0.8, label="one period")
    ax.set_xlabel("latency from /joint_states to the next /joint_commands [ms]")
    ax.set_ylabel("samples")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
