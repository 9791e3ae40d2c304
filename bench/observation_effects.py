"""What shapes what the policy sees: each effect's size in the sim, modelled or not.

Prints, for each effect the issue of the anchored simulation lists, a measurement:

* encoder resolution and the ODrive's velocity estimate: the firmware's PLL (fw-v0.5.4
  ``encoder.cpp`` ``Encoder::update``: floor to counts, ``pll_kp = 2 bw``,
  ``pll_ki = pll_kp^2 / 4``) run at 8 kHz on a joint trajectory of the sim (interpolated
  between physics steps), against the true velocity and against the sim's model (the count
  and a 2 / bw delay);
* the torque as the firmware reports it: the controller's output at the read instant against
  the torque the physics engine applied over the period;
* the belt's compliance: the held robot's CG / PF with the cascade's stiffness in series with
  a belt (``--belt-stiffness``, N·m/rad at the link);
* the foot's rubber: CG / PF and LEVEL's eta_PF with the contact stiffness x0.6, x1, x1.5 and
  with PyBullet's rigid contact (joint chatter);
* the host's latency: LEVEL's eta_PF at 0-3 periods of observation delay.

    . scripts/env.sh && python bench/observation_effects.py [--duration-s 20]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np

from doggo_policy import contract
from doggo_policy.actuator import ODRIVE
from doggo_sim import cli
from doggo_sim.control.level import LevelController, level_gains_for
from doggo_sim.experiments.conditions import NAMED_CONDITIONS, Condition
from doggo_sim.learning.env import DoggoBalanceEnv
from doggo_sim.learning.env_config import DisturbanceConfig, EpisodeConfig, NoiseConfig
from doggo_sim.learning.rollout import run_episode
from doggo_sim.physics.robot_model import RobotParams
from doggo_sim.physics.world import SimConfig

TRAIN_CONDITION = Condition(100.0, 90.0)


def episode(cfg: SimConfig, seconds: float, level: bool, latency: int = 0, cond=None) -> dict:
    """One episode (held robot or LEVEL); mean tilts and per-step records."""
    c = cond or NAMED_CONDITIONS["real10"]
    amplitude = {} if c.amplitude_m is None else {"amplitude_m": c.amplitude_m}
    env = DoggoBalanceEnv(
        DisturbanceConfig(delta_deg_s=c.delta_deg_s, epsilon_deg=c.epsilon_deg, **amplitude),
        noise=NoiseConfig(obs_noise=0.0, action_noise=0.0, latency_steps=latency),
        episode=EpisodeConfig(seconds=seconds),
        sim_config=cfg,
    )
    ctrl = LevelController(level_gains_for(latency)) if level else None
    rec = {"robot": [], "bench": [], "q": [], "dq_true": [], "dq_obs": [], "tau": [], "t": []}

    def record(info: dict) -> None:
        q, dq = env.world.true_joint_state()
        for k, v in (("robot", info["tilt_robot_rad"]), ("bench", info["tilt_bench_rad"]),
                     ("q", q), ("dq_true", dq), ("dq_obs", env.world.joint_states()[1]),
                     ("tau", env.world.torques.copy()), ("t", info["time_s"])):  # fmt: skip
            rec[k].append(v)

    try:
        ep = run_episode(env, ctrl, 0, on_step=record)
    finally:
        env.close()
    out = {k: np.array(v) for k, v in rec.items()}
    out["eta"] = ep.tilts.eta_percent
    out["ratio"] = ep.tilts.mean_robot / ep.tilts.mean_reference
    return out


def firmware_pll(t: np.ndarray, q: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """PLL position / velocity estimates [link rad, rad/s] at the sample times ``t`` of a link
    trajectory ``q`` (linear between samples), run at the firmware's rate on counts."""
    g, cpr, bw = contract.GEAR_RATIO, ODRIVE.encoder_cpr, ODRIVE.encoder_bandwidth
    dt, kp = 1.0 / rate_hz, 2.0 * bw
    ki = 0.25 * kp * kp
    fine_t = np.arange(t[0], t[-1], dt)
    counts = np.floor(np.interp(fine_t, t, q) * g / (2 * math.pi) * cpr)
    pos, vel = counts[0], 0.0
    pos_out, vel_out = np.empty_like(fine_t), np.empty_like(fine_t)
    for i, c in enumerate(counts):
        pos += dt * vel
        err = c - math.floor(pos)
        pos += dt * kp * err
        vel += dt * ki * err
        pos_out[i], vel_out[i] = pos, vel
    scale = 2 * math.pi / (cpr * g)
    return np.interp(t, fine_t, pos_out) * scale, np.interp(t, fine_t, vel_out) * scale


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def encoder_and_pll(seconds: float) -> None:
    ep = episode(SimConfig(), seconds, level=True)
    t, q, dq = ep["t"], ep["q"][:, 0], ep["dq_true"][:, 0]
    _, vel_fw = firmware_pll(t, q, ODRIVE.control_rate_hz)
    n = len(t) // 10  # skip the PLL's start
    print("encoder + PLL (LEVEL at real10, joint 0, 100 Hz reads):")
    print(f"  true velocity rms {rms(dq[n:]):.3f} rad/s")
    print(f"  firmware PLL - true velocity: rms {rms(vel_fw[n:] - dq[n:]):.4f} rad/s")
    print(f"  firmware PLL - sim model (count + delay): rms "
          f"{rms(vel_fw[n:] - ep['dq_obs'][n:, 0]):.4f} rad/s")  # fmt: skip
    print(f"  one count = {2 * math.pi / (ODRIVE.encoder_cpr * contract.GEAR_RATIO) * 1e3:.2f} mrad"
          f"; the paper's 5 % observation noise on this joint: "
          f"{0.05 * rms(q[n:]) * 1e3:.1f} mrad, {0.05 * rms(dq[n:]):.4f} rad/s; the sim's PLL "
          f"noise {SimConfig().encoder.velocity_noise_rad_s} rad/s")  # fmt: skip


def reported_torque(seconds: float) -> None:
    ep = episode(SimConfig(), seconds, level=True)
    ep11 = episode(SimConfig(motor_strength=1.1), seconds, level=True)
    print("reported torque (LEVEL at real10): controller output, rms "
          f"{rms(ep['tau']):.3f} N·m; with a 10 % stronger motor the robot's eta_PF "
          f"{ep['eta']:.1f} -> {ep11['eta']:.1f} %, reported torque rms {rms(ep11['tau']):.3f}")  # fmt: skip


def belt(seconds: float, k_belt: float) -> None:
    base = SimConfig()
    k_servo = base.actuator.stiffness
    k_series = 1.0 / (1.0 / k_servo + 1.0 / k_belt)
    soft = replace(base, odrive=replace(ODRIVE, pos_gain=ODRIVE.pos_gain * k_series / k_servo))
    a, b = episode(base, seconds, False), episode(soft, seconds, False)
    print(f"belt ({k_belt:g} N·m/rad in series with the cascade's {k_servo:.2f}): held robot "
          f"CG/PF {a['ratio']:.4f} -> {b['ratio']:.4f}")  # fmt: skip


def feet(seconds: float) -> None:
    print(
        "rubber foot (contact stiffness factor): CG/PF at real10, LEVEL eta_PF at 100/90, "
        "joint velocity rms of the held robot on a still platform"
    )
    k0 = RobotParams().foot_contact_stiffness_n_per_m
    c0 = RobotParams().foot_contact_damping_n_s_per_m
    for label, k, c in (
        ("x0.6", 0.6, math.sqrt(0.6)),
        ("x1", 1.0, 1.0),
        ("x1.5", 1.5, math.sqrt(1.5)),
    ):
        cfg = SimConfig(robot=RobotParams(foot_contact_stiffness_n_per_m=k0 * k,
                                          foot_contact_damping_n_s_per_m=c0 * c))  # fmt: skip
        held = episode(cfg, seconds, False)
        lev = episode(cfg, seconds, True, cond=TRAIN_CONDITION)
        print(f"  {label}: CG/PF {held['ratio']:.3f}, LEVEL {lev['eta']:.1f} %")
    rigid = SimConfig(robot=RobotParams(foot_contact_stiffness_n_per_m=None))
    still = replace(NAMED_CONDITIONS["real10"], amplitude_m=0.0)
    for label, cfg in (("rubber", SimConfig()), ("rigid", rigid)):
        ep = episode(cfg, 5.0, False, cond=still)
        print(
            f"  {label} contact, still platform: joint velocity rms {rms(ep['dq_true'][200:]):.3f} rad/s"
        )


def latency(seconds: float) -> None:
    etas = [episode(SimConfig(), seconds, True, lat, TRAIN_CONDITION)["eta"] for lat in range(4)]
    print(
        "host latency: LEVEL (gains per delay) eta_PF at 100/90 with 0-3 periods: "
        + " / ".join(f"{e:.1f}" for e in etas)
        + " %"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    cli.add_duration(ap, 20.0, "simulated seconds per episode")
    ap.add_argument("--belt-stiffness", type=float, default=500.0,
                    help="belt's torsional stiffness at the link [N·m/rad] (docs/actuator.md)")  # fmt: skip
    args = ap.parse_args(argv)
    encoder_and_pll(args.duration_s)
    reported_torque(args.duration_s)
    belt(args.duration_s, args.belt_stiffness)
    feet(args.duration_s)
    latency(args.duration_s)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
