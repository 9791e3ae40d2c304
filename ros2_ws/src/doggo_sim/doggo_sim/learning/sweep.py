"""A set of trainings (configs x seeds) as separate ``train`` processes on Ray, gathered into
one table with seed statistics.

    ros2 run doggo_sim sweep --configs scratch.yaml,scratch_rig.yaml --seeds 0,1,2,3,4 \\
        --out-dir runs/sweep [--total-steps N] [--ray-address local|HOST:PORT] [--workers 2]

Each run is ``train --config C --seed S --run-dir OUT_DIR/<config>-s<seed>`` in its own
process (one Ray task of one CPU each: ``local`` starts Ray on this machine with ``--workers``
CPUs, an address joins a cluster whose nodes have this workspace installed).  A run that dies
is reported with its exit status and the tail of its log, never dropped.  ``--resume`` goes on
with a stopped sweep in the same OUT_DIR: a run whose directory exists continues from its last
checkpoint (``train --resume``), the others start.  The gathered
``sweep.json``, ``sweep.md`` (per run and per config: the interquartile mean over seeds with a
95 % bootstrap confidence interval by ``rliable``, the median and the worst seed) and
``curves.png`` go to OUT_DIR (:mod:`doggo_sim.learning.sweep_stats`).  Config names without a
directory are looked up in the committed ``config/``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from doggo_sim import cli
from doggo_sim.learning.sweep_stats import SweepRun, write_report
from doggo_sim.learning.train_config import CONFIG_DIR

LOG_TAIL = 1500  #: characters of a dead run's log in the report


@dataclass(frozen=True)
class RunSpec:
    """One training of a sweep: ``train --config C --seed S --run-dir D [--total-steps N]``,
    with ``resume`` continuing D where it exists."""

    config: str
    seed: int
    run_dir: str
    total_steps: int | None = None
    resume: bool = False

    @property
    def continues(self) -> bool:
        """Whether the run goes on in an existing run directory."""
        return self.resume and Path(self.run_dir).is_dir()

    def command(self) -> list[str]:
        """The ``train`` process of this run."""
        cmd = [sys.executable, "-m", "doggo_sim.learning.train", "--config", self.config]
        cmd += ["--seed", str(self.seed), "--run-dir", self.run_dir, "--no-progress"]
        cmd += ["--resume"] if self.continues else []
        n = self.total_steps
        return cmd + ([] if n is None else ["--total-steps", str(n)])


def run_training(spec: RunSpec) -> SweepRun:
    """Run one training to its end (a Ray task); its output goes to ``run_dir/train.log``
    (appended to where the run is continued)."""
    cmd, mode = spec.command(), "a" if spec.continues else "w"
    out = Path(spec.run_dir)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "train.log"
    t0 = time.perf_counter()
    with log.open(mode) as f:
        done = subprocess.run(
            cmd,
            stdout=f,
            stderr=subprocess.STDOUT,
            env={**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
        )
    tail = log.read_text(errors="replace")[-LOG_TAIL:] if done.returncode else ""
    return SweepRun(
        spec.config, spec.seed, spec.run_dir, done.returncode, time.perf_counter() - t0, tail
    )


def resolve_config(name: str) -> Path:
    """A config path, or a name in the committed config directory."""
    path = Path(name)
    if not path.is_file() and (CONFIG_DIR / name).is_file():
        path = CONFIG_DIR / name
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no config {name!r} (nor in {CONFIG_DIR})")
    return path


def run_sweep(
    configs: list[Path],
    seeds: list[int],
    root: Path,
    total_steps: int | None,
    address: str,
    workers: int,
    resume: bool = False,
) -> list[SweepRun]:
    """Every (config, seed) as a Ray task; results in config, seed order."""
    import ray

    if not ray.is_initialized():
        kwargs: dict = {"include_dashboard": False, "log_to_driver": False}
        if address == "local":
            kwargs["num_cpus"] = workers
        ray.init(address=address, **kwargs)
    task = ray.remote(num_cpus=1, max_retries=0)(run_training)
    specs = [
        RunSpec(str(c), s, str(root / f"{c.stem}-s{s}"), total_steps, resume)
        for c in configs
        for s in seeds
    ]
    jobs = [(spec, task.remote(spec)) for spec in specs]
    runs = []
    for spec, ref in jobs:
        try:
            runs.append(ray.get(ref))
        except Exception as exc:  # a task Ray itself lost (a node died): reported, not dropped
            runs.append(SweepRun(spec.config, spec.seed, spec.run_dir, None, None, f"ray: {exc}"))
        print(f"sweep: {Path(spec.config).stem} seed {spec.seed}: {_status(runs[-1])}", flush=True)
    return runs


def _status(run: SweepRun) -> str:
    if not run.died:
        return f"done in {run.wall_s:.0f} s"
    return f"DIED (exit {run.returncode}); log tail: {run.log_tail.strip().splitlines()[-1:]}"


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sweep", description=__doc__.split("\n\n")[0])
    ap.add_argument("--configs", required=True, help="comma-separated config files or names")
    ap.add_argument("--seeds", default="0,1,2,3,4", help="comma-separated training seeds")
    cli.add_output_dir(ap, "--out-dir", Path("runs") / "sweep", "where the runs go")
    ap.add_argument("--total-steps", type=cli.non_negative_int, help="each run's budget")
    ap.add_argument("--ray-address", default="local", help="'local' or a cluster address")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="local Ray CPUs")
    ap.add_argument("--bar-eta-pf", type=float, default=70.5, help="the time bar's eta_PF [%%]")
    ap.add_argument("--resume", action="store_true", help="continue the runs already in --out-dir")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``sweep``: exit 0 when every run finished, 1 when one died."""
    ap = _parser()
    args = ap.parse_args(argv)
    try:
        configs = [resolve_config(c.strip()) for c in args.configs.split(",") if c.strip()]
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except (argparse.ArgumentTypeError, ValueError) as exc:
        ap.error(str(exc))
    taken = [d for c in configs for s in seeds if (d := args.out_dir / f"{c.stem}-s{s}").exists()]
    if taken and not args.resume:  # a second sweep into the same runs would mix their rows
        ap.error(f"{taken[0]} exists already: give the sweep a new --out-dir, or --resume")
    runs = run_sweep(
        configs,
        seeds,
        args.out_dir,
        args.total_steps,
        args.ray_address,
        args.workers,
        args.resume,
    )
    write_report(runs, args.out_dir, args.bar_eta_pf)
    print(f"sweep: report in {args.out_dir / 'sweep.md'}")
    return 1 if any(r.died for r in runs) else 0


if __name__ == "__main__":
    raise SystemExit(main())
