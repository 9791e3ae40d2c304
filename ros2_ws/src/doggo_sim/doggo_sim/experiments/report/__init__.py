"""The paper's simulation experiments, reproduced for PF, CG, EG, REF19 and LEVEL, in one folder.

    ros2 run doggo_sim report --out-dir reports/latest [--duration-s 30]
        [--policy PATH] [--quick] [--seed N] [--latency-steps K] [--workers N]
        [--ray-address ADDR] [--no-progress] [--ref19-model PATH] [--rig-table4 FILE]
        [--engine mujoco] [--compare-engine ENGINE] [--sim-params FILE]

(``scripts/ros2run doggo_sim report`` without a ROS install.)  One batch of evaluation runs
(:func:`doggo_sim.experiments.runner.run_specs`: every local core by default, or Ray), then:

* Tables 1-3 (``table1_mean_tilts``, ``table2_eta_EG``, ``table3_eta_REF19`` and the same for
  LEVEL, ``table2L_eta_LEVEL``): 18 conditions (delta x epsilon), sine bench, ``--duration-s``
  per run, seed ``--seed``; our number beside the paper's in every cell of the markdown;
* Table 4 (``table4_real``): PF, CG, EG and LEVEL at the named conditions ``real10`` /
  ``real20`` (the paper's real-robot runs, motor period 10 / 20 s; two motor periods each):
  min / mean / max theta_z, eta and CG / PF beside the paper's real-world figures;
* Figure 10 (``fig10_robustness``): EG, REF19 and LEVEL with trunk mass 3 / 5 kg and observed
  velocities / torques scaled by e_v, e_t = 0.5 / 2 against the baseline (4.16 kg, e = 1), at
  delta = 100 and every epsilon; the baseline runs are the Table 1 runs;
* Figures 11-12 (``boundary``): ramp bench at 1 and 5 deg/s up to 45 deg, each run lasting until
  the ramp has ended plus 10 s (``--quick``: at most ``--duration-s``); the bench tilt at the fall;
* Table 5 (``table5_random``): random Euler-angle bench, min / mean / max theta_z and eta;
* small tilts (``small_tilts``): per-sample eta_PF of the Table 1 runs binned by bench tilt
  (bins from 0 to 0.5, 1, 1.5 deg and up): how the controllers behave below 1.5 deg;
* figures (PNG): ``fig6_timeseries``, ``fig7_tilt_vs_bench``, ``fig8_9_eta_distributions``,
  ``fig10_robustness``, ``fig11_12_ramp``, ``fig19_random``, ``small_tilts``;
* with ``--compare-engine ENGINE`` (the other engine): the EG and LEVEL runs of Tables 1-3 and
  4 again on that engine (same seed, duration, delay and plant, in the same batch) and the
  sim-to-sim table (``sim_to_sim``, :mod:`.sim_to_sim`): per condition each group's eta_PF on
  both engines, the gap MuJoCo - PyBullet and the falls; under it the worst gaps, the falls and
  EG's wins over LEVEL on each engine (docs/sim_to_sim.md); ``report.json``'s ``"sim_to_sim"``
  and ``"compare_sim"`` (the other engine's ``"sim"``);
* ``summary.md`` (every table, the figures and the plain statement of where LEVEL or REF19
  beat EG), ``report.json`` (everything, machine-readable) and ``runs.json`` (every run).

Each table is written as ``.csv``, ``.json`` and ``.md``; under each table that compares
controllers, a line names the best one by that table's numbers.  The paper's Table 4/5 numbers
are from its real robot; ours are simulated and are put beside them only for scale.
``--sim-params FILE`` (``identify``'s overlay) is every run's plant: its trunk mass (Fig. 10's
mass variants keep theirs), motor strength, feet, frictions, IMU mount and delay (replacing
``--latency-steps``); ``report.json`` / ``runs.json``'s ``"sim"`` block holds the file and values.
``--quick``: 2 conditions of Tables 1-3, one robustness condition, 5 s runs unless
``--duration-s`` is given (for tests and smoke runs).

Modules: :mod:`.plan` (the runs), :mod:`.aggregate` (means, bins), :mod:`.tables`,
:mod:`.sim_to_sim`, :mod:`.figures`, :mod:`.verdicts`, :mod:`.summary`, :mod:`.build`
(orchestration and ``main``); the paper's numbers are :mod:`doggo_sim.experiments.paper_data`.
"""

from doggo_sim.experiments.paper_data import PAPER_ETA
from doggo_sim.experiments.report.build import (
    FIGURE_FILES,
    SIM_TO_SIM_FILE,
    TABLE_FILES,
    build,
    main,
)
from doggo_sim.experiments.report.plan import TABLE4_GROUPS, plan

__all__ = [
    "FIGURE_FILES",
    "PAPER_ETA",
    "SIM_TO_SIM_FILE",
    "TABLE4_GROUPS",
    "TABLE_FILES",
    "build",
    "main",
    "plan",
]
