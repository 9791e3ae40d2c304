"""``identify`` against a known answer: bags recorded on physics the fit is not told (trunk
4.5 kg, motor strength 0.9, a delay of 3 periods), a held-out bag of another bench motion.

A bench recording constrains the trunk mass only through its ratio to the motor strength (the
trunk's dynamics and the joints' sag go as m / s; only the 0.64 kg of legs and the rotors tell
them apart), so the fit holds the strength at the model's 1.0 and must find the mass that
stands for both, 4.5 / 0.9 = 5.0 kg; the last test shows that degeneracy.
"""

from __future__ import annotations

import json

import pytest

from bench_driver.profiles import make_profile
from doggo_sim.physics.world import DoggoWorld
from doggo_sim.rig_data.bag_reader import read_bag
from doggo_sim.rig_data.bag_writer import write_bag
from doggo_sim.rig_data.identify import main
from doggo_sim.rig_data.replay import replay_report
from doggo_sim.rig_data.sim_params import SimParams, load_sim_params, save_sim_params
from doggo_sim.rig_data.sim_run import policy_controller, run_sim

TRUTH = SimParams(trunk_mass_kg=4.5, motor_strength=0.9, latency_steps=3)
EFFECTIVE_MASS_KG = TRUTH.trunk_mass_kg / TRUTH.motor_strength


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("identify")
    ctl = policy_controller()
    fit = run_sim(DoggoWorld(), make_profile(mode="random", seed=4), TRUTH, ctl, 1.5)
    sine = make_profile(mode="sine", delta_deg_s=100.0, epsilon_deg=90.0)
    held = run_sim(DoggoWorld(), sine, TRUTH, ctl, 1.5)
    return write_bag(fit, d / "fit"), write_bag(held, d / "held_out"), ctl


def test_identify_recovers_the_mass_and_the_delay_and_halves_the_gap(bags, tmp_path):
    fit, held, _ = bags
    out = tmp_path / "id"
    args = [str(fit), "--held-out", str(held), "--fit",
            "trunk_mass_kg,imu_mount_pitch_rad,latency_steps", "--restarts", "2",
            "--max-evals", "20", "--delays", "1", "--out-dir", str(out)]  # fmt: skip
    assert main(args) == 0
    doc = json.loads((out / "identify.json").read_text())
    best = load_sim_params(out / "sim_params.yaml")
    assert best.as_dict() == doc["best"]
    assert best.latency_steps == TRUTH.latency_steps
    assert best.trunk_mass_kg == pytest.approx(EFFECTIVE_MASS_KG, rel=0.05)
    assert abs(best.imu_mount_pitch_rad) < 0.005  # the truth has no mount error
    assert len(doc["restarts"]) == 2 and doc["spread"]["trunk_mass_kg"]["std"] >= 0.0
    (before,), (after,) = doc["gap_before_held_out"], doc["gap_after_held_out"]
    assert after["cost"] <= 0.5 * before["cost"], (before["cost"], after["cost"])
    assert after["tilt_rms_diff_rad"] < before["tilt_rms_diff_rad"]


def test_with_the_trunk_weighed_identify_recovers_the_strength(bags, tmp_path):
    """The lab weighs the trunk (a scale, not a bag): held fixed, the strength is found."""
    fit, held, _ = bags
    measured = save_sim_params(SimParams(trunk_mass_kg=TRUTH.trunk_mass_kg), tmp_path / "m.yaml")
    out = tmp_path / "id"
    args = [str(fit), "--held-out", str(held), "--sim-params", str(measured), "--fit",
            "motor_strength,latency_steps", "--restarts", "1", "--max-evals", "20",
            "--delays", "1", "--out-dir", str(out)]  # fmt: skip
    assert main(args) == 0
    best = load_sim_params(out / "sim_params.yaml")
    assert best.trunk_mass_kg == TRUTH.trunk_mass_kg  # measured, held: exact by construction
    assert best.motor_strength == pytest.approx(TRUTH.motor_strength, rel=0.05)
    assert best.latency_steps == TRUTH.latency_steps
    doc = json.loads((out / "identify.json").read_text())
    (before,), (after,) = doc["gap_before_held_out"], doc["gap_after_held_out"]
    assert after["cost"] <= 0.5 * before["cost"], (before["cost"], after["cost"])


def test_a_bad_measured_file_is_one_line(bags, tmp_path, capsys):
    (tmp_path / "bad.yaml").write_text("trunk_mass_kg: -1\n")
    args = [str(bags[0]), "--sim-params", str(tmp_path / "bad.yaml"), "--out-dir", str(tmp_path)]
    assert main(args) == 2
    assert "identify: error: --sim-params:" in capsys.readouterr().err


def test_a_bench_recording_sees_mass_over_strength(bags):
    """Mass and strength scaled together leave a far smaller gap than the mass alone."""
    fit, _, ctl = bags
    bag = read_bag(fit)

    def cost(**values: float) -> float:
        r = replay_report(bag, TRUTH.with_values(**values), ctl, 0.5)
        return r["tilt_rms_diff_rad"] + r["joint_rms_rad"]

    both = cost(trunk_mass_kg=4.5 * 1.1, motor_strength=0.9 * 1.1)
    mass_only = cost(trunk_mass_kg=4.5 * 1.1)
    assert both < 0.3 * mass_only, (both, mass_only)
