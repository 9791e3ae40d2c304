"""``pipeline``: one command that runs the bundled policy file's whole chain into ``--out-dir``.

``ros2 run doggo_sim pipeline --out-dir DIR [--pipeline FILE] [--steps-scale X] [--force]``
reads a pipeline file (default ``config/pipeline_bundled.yaml``): SAC stages in order (``name``,
``config``, ``init_from`` an earlier stage, optionally ``total_steps`` replacing the config's),
then a ``distill`` step (``from`` a stage, its ``policy`` file, ``settings``, ``workers``), the
``output`` file's name and, optionally, ``bundle`` (where ``--bundle`` copies the result).

Each step is the documented command (``train --config CONFIG --init-from DIR/PREV --run-dir
DIR/NAME``, ``distill --policy ... --output ...``), printed before it runs, as a subprocess.
A step that finished (``DIR/NAME/pipeline_stage.json``) is skipped on the next invocation; an
interrupted SAC stage continues with ``train --resume``.  The pipeline refuses to start on a git
checkout with uncommitted changes to tracked files (exit 2) unless ``--force``, which records
``dirty: true``.

``--steps-scale X`` (0 < X <= 1) is a smoke run: every stage's ``total_steps`` and
``sac.learning_starts`` (a total rounded to a multiple of ``sac.train_freq``), and distill's ``rounds``, ``updates`` and episode counts, are scaled
by X (rounded; a count above 0 stays at least 1).

The output file's ``provenance`` gains ``stages`` (each stage's resolved config after
``extends``, its SHA-256, steps, seed, the checkpoint it started from, the command, the commit)
and ``pipeline`` (the pipeline file's SHA-256, the scale, the commit and dirty flag, the Python
version, the training packages' versions and ``requirements.lock``'s SHA-256).
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from doggo_policy.policy_file import config_hash, copy_with_provenance, load_policy
from doggo_sim import cli
from doggo_sim.learning.distill import DistillSettings
from doggo_sim.learning.provenance import environment, file_sha256, git_commit
from doggo_sim.learning.train_config import CONFIG_DIR, load_config

#: The checkout holding this module (its ``requirements.lock``, the default ``--repo``).
ROOT = Path(__file__).resolve().parents[5]
DEFAULT_PIPELINE = CONFIG_DIR / "pipeline_bundled.yaml"
#: A finished step's record, in its directory.
DONE_NAME = "pipeline_stage.json"
#: Distill settings that are counts of work, scaled by ``--steps-scale``.
_SCALED_DISTILL = ("rounds", "updates", "ramp_episodes", "sine_episodes", "random_episodes")


class PipelineError(Exception):
    """A bad pipeline file, a refused start or a failed step (one line, exit 2)."""


def scaled(count: int, scale: float) -> int:
    """``count`` x ``scale`` rounded; a count above 0 stays at least 1."""
    return max(1, round(count * scale)) if count > 0 else 0


def scaled_total(total: int, scale: float, train_freq: int) -> int:
    """A stage's scaled ``total_steps``: a multiple of ``train_freq``, since SB3 collects
    ``train_freq`` steps at a time and would overshoot any other total."""
    return total if scale == 1.0 else max(1, round(total * scale / train_freq)) * train_freq


@dataclass(frozen=True)
class Stage:
    """One SAC stage: its committed config, the stage it starts from and its step budget."""

    name: str
    config: Path
    init_from: str | None
    config_total_steps: int  #: the committed total (the config's, or the pipeline's override)
    total_steps: int  #: what this run trains to (scaled)
    learning_starts: int | None  #: scaled sac.learning_starts (None at scale 1: the config's)
    overrides: dict[str, Any] = field(default_factory=dict)

    def resolved(self) -> dict[str, Any]:
        """The committed config after ``extends`` with the pipeline's overrides (unscaled)."""
        return load_config(self.config, self.overrides).as_dict()


@dataclass(frozen=True)
class Distill:
    """The distill step: the source stage's file, the settings as run (scaled) and as written."""

    name: str
    source: str
    policy: str
    workers: int
    settings: DistillSettings
    config_settings: DistillSettings


@dataclass(frozen=True)
class Plan:
    """A pipeline file read and checked, at a steps scale."""

    path: Path
    scale: float
    stages: tuple[Stage, ...]
    distill: Distill
    output: str
    bundle: Path | None


def _keys(entry: Any, where: str, allowed: set[str], required: set[str]) -> dict[str, Any]:
    if not isinstance(entry, dict):
        raise PipelineError(f"{where}: must be a mapping")
    if unknown := set(entry) - allowed:
        raise PipelineError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    if missing := required - set(entry):
        raise PipelineError(f"{where}: missing key(s) {', '.join(sorted(missing))}")
    return entry


def _stage(entry: Any, index: int, base: Path, earlier: list[str], scale: float) -> Stage:
    where = f"stages[{index}]"
    e = _keys(entry, where, {"name", "config", "init_from", "total_steps"}, {"name", "config"})
    name, init = str(e["name"]), e.get("init_from")
    if name in earlier or name in ("", ".", ".."):
        raise PipelineError(f"{where}: stage name {name!r} is empty or used twice")
    if init is not None and init not in earlier:
        raise PipelineError(f"{where}: init_from {init!r} is not an earlier stage")
    if index > 0 and init is None:
        raise PipelineError(f"{where}: every stage after the first starts from an earlier one")
    overrides = {"total_steps": int(e["total_steps"])} if "total_steps" in e else {}
    config = (base / str(e["config"])).resolve()
    cfg = load_config(config, overrides)
    return Stage(
        name=name,
        config=config,
        init_from=init,
        config_total_steps=cfg.total_steps,
        total_steps=scaled_total(cfg.total_steps, scale, cfg.sac.train_freq),
        learning_starts=None if scale == 1.0 else scaled(cfg.sac.learning_starts, scale),
        overrides=overrides,
    )


def _distill(entry: Any, stages: list[str], scale: float) -> Distill:
    allowed = {"name", "from", "policy", "workers", "settings"}
    e = _keys(entry, "distill", allowed, {"name", "from", "policy"})
    if e["from"] not in stages:
        raise PipelineError(f"distill: from {e['from']!r} is not a stage")
    if str(e["name"]) in stages:
        raise PipelineError(f"distill: name {e['name']!r} is a stage's")
    given = e.get("settings") or {}
    names = {f.name for f in fields(DistillSettings)}
    if not isinstance(given, dict) or set(given) - names:
        raise PipelineError(f"distill.settings: unknown key(s) {sorted(set(given) - names)}")
    try:
        values: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in given.items()
        }
        written = DistillSettings(**values)
        counts = {k: scaled(getattr(written, k), scale) for k in _SCALED_DISTILL}
        run = DistillSettings(**{**asdict(written), **counts})
    except (TypeError, ValueError) as exc:
        raise PipelineError(f"distill.settings: {exc}") from None
    workers = int(e.get("workers", 2))
    return Distill(str(e["name"]), str(e["from"]), str(e["policy"]), workers, run, written)


def load_plan(path: Path, scale: float = 1.0) -> Plan:
    """Read and check a pipeline file (PipelineError names what is wrong)."""
    if not 0.0 < scale <= 1.0:
        raise PipelineError(f"--steps-scale must be 0 < X <= 1, got {scale}")
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise PipelineError(f"{path}: {exc}") from None
    keys = {"stages", "distill", "output", "bundle"}
    data = _keys(data, str(path), keys, {"stages", "distill", "output"})
    if not isinstance(data["stages"], list) or not data["stages"]:
        raise PipelineError(f"{path}: stages must be a non-empty list")
    base = Path(path).resolve().parent
    names: list[str] = []
    stages: list[Stage] = []
    for i, entry in enumerate(data["stages"]):
        stages.append(_stage(entry, i, base, names, scale))
        names.append(stages[-1].name)
    bundle = data.get("bundle")
    return Plan(
        path=Path(path),
        scale=scale,
        stages=tuple(stages),
        distill=_distill(data["distill"], names, scale),
        output=str(data["output"]),
        bundle=None if bundle is None else (base / str(bundle)).resolve(),
    )


def _rel(path: Path) -> str:
    """``path`` relative to the checkout where it lies in it (the record stays portable)."""
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def train_command(stage: Stage, out: Path, resume: bool) -> list[str]:
    """The stage's ``train`` command line (``--resume`` continues an interrupted one)."""
    cmd = [sys.executable, "-m", "doggo_sim.learning.train", "--config", str(stage.config)]
    cmd += ["--run-dir", str(out / stage.name), "--total-steps", str(stage.total_steps)]
    if stage.learning_starts is not None:
        cmd += ["--learning-starts", str(stage.learning_starts)]
    if resume:
        cmd.append("--resume")
    elif stage.init_from is not None:
        cmd += ["--init-from", str(out / stage.init_from)]
    return [*cmd, "--no-progress"]


def distill_command(d: Distill, out: Path, output: str) -> list[str]:
    """The ``distill`` command line: every setting as its flag."""
    cmd = [sys.executable, "-m", "doggo_sim.learning.distill"]
    cmd += ["--policy", str(out / d.source / d.policy), "--output", str(out / d.name / output)]
    cmd += ["--workers", str(d.workers)]
    for key, value in asdict(d.settings).items():
        values = value if isinstance(value, tuple) else (value,)
        cmd += ["--" + key.replace("_", "-"), *(str(v) for v in values)]
    return cmd


def _run(name: str, cmd: list[str]) -> float:
    """Print and run one step's command; its wall time [s] (PipelineError if it fails)."""
    print(f"pipeline: {name}: {shlex.join(cmd)}", flush=True)
    start = time.time()
    done = subprocess.run(cmd, check=False)
    if done.returncode != 0:
        raise PipelineError(f"step {name} failed (exit {done.returncode}): {shlex.join(cmd)}")
    return round(time.time() - start, 1)


def _finished(step_dir: Path, expect: dict[str, Any]) -> dict[str, Any] | None:
    """A finished step's record, None if it has not finished; PipelineError if it was made by
    another plan (another config, scale or source), which a resumed run must not mix in."""
    path = step_dir / DONE_NAME
    if not path.is_file():
        return None
    record: dict[str, Any] = json.loads(path.read_text())
    for key, value in expect.items():
        if record.get(key) != value:
            raise PipelineError(
                f"{path}: made with another {key} ({record.get(key)!r}, now {value!r}): "
                "use another --out-dir"
            )
    print(f"pipeline: {step_dir.name}: finished, skipped ({path})", flush=True)
    return record


def _start_record(stage: Stage, out: Path) -> dict[str, Any]:
    """Where the stage starts: step 0, or the ``init_from`` stage's last checkpoint (its steps
    and SHA-256), written before the stage runs so that a resumed stage keeps it."""
    path = out / stage.name / "pipeline_start.json"
    if path.is_file():
        start: dict[str, Any] = json.loads(path.read_text())
        return start
    start = {"init_from": stage.init_from, "steps": 0, "checkpoint_sha256": None}
    if stage.init_from is not None:
        ck = out / stage.init_from / "checkpoints"
        start["steps"] = json.loads((ck / "latest.json").read_text())["steps"]
        start["checkpoint_sha256"] = file_sha256(ck / "latest_model.zip")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(start, indent=1))
    return start


def run_stage(stage: Stage, number: int, out: Path, git: dict[str, Any] | None) -> dict[str, Any]:
    """Run (or skip, when finished) one SAC stage; its record."""
    run_dir, resolved = out / stage.name, stage.resolved()
    expect = {"config_sha256": config_hash(resolved), "total_steps": stage.total_steps}
    if (done := _finished(run_dir, expect)) is not None:
        return done
    resume = (run_dir / "checkpoints" / "latest_model.zip").exists()
    start = _start_record(stage, out)
    cmd = train_command(stage, out, resume)
    wall = _run(stage.name, cmd)
    ck = run_dir / "checkpoints"
    end = int(json.loads((ck / "latest.json").read_text())["steps"])
    if end != stage.total_steps:
        raise PipelineError(f"stage {stage.name} ended at {end} steps, not {stage.total_steps}")
    record = {
        "stage": number,
        "name": stage.name,
        "tool": "train",
        "config": _rel(stage.config),
        "overrides": stage.overrides,
        "resolved_config": resolved,
        **expect,
        "config_total_steps": stage.config_total_steps,
        "steps": [int(start["steps"]), end],
        "seed": resolved["seed"],
        "learning_starts": stage.learning_starts or resolved["sac"]["learning_starts"],
        "init_from": start["init_from"],
        "init_checkpoint_sha256": start["checkpoint_sha256"],
        "final_checkpoint_sha256": file_sha256(ck / "latest_model.zip"),
        "run_config_sha256": config_hash(yaml.safe_load((run_dir / "config.yaml").read_text())),
        "command": shlex.join(train_command(stage, out, False)),
        "resumed": resume,
        "wall_s": wall,
        "git": git,
    }
    (run_dir / DONE_NAME).write_text(json.dumps(record, indent=1))
    return record


def run_distill(plan: Plan, out: Path, git: dict[str, Any] | None) -> dict[str, Any]:
    """Run (or skip, when finished) the distill step; its record."""
    d = plan.distill
    source = out / d.source / d.policy
    expect = {"settings": asdict(d.settings), "source_sha256": file_sha256(source)}
    expect = json.loads(json.dumps(expect))  # tuples as the record's lists
    if (done := _finished(out / d.name, expect)) is not None:
        return done
    cmd = distill_command(d, out, plan.output)
    wall = _run(d.name, cmd)
    record = {
        "stage": len(plan.stages) + 1,
        "name": d.name,
        "tool": "distill",
        "from": d.source,
        "policy": f"{d.source}/{d.policy}",
        **expect,
        "config_settings": json.loads(json.dumps(asdict(d.config_settings))),
        "seed": d.settings.seed,
        "workers": d.workers,
        "output_sha256": file_sha256(out / d.name / plan.output),
        "command": shlex.join(cmd),
        "wall_s": wall,
        "git": git,
    }
    (out / d.name / DONE_NAME).write_text(json.dumps(record, indent=1))
    return record


def checked_git(repo: Path, force: bool) -> dict[str, Any] | None:
    """``repo``'s commit and dirty flag; PipelineError on a dirty tree (or none) unless
    ``force``."""
    git = git_commit(repo)
    if force:
        return git
    if git is None:
        raise PipelineError(f"{repo} is not a git checkout, so no commit can be recorded (--force)")
    if git["dirty"]:
        raise PipelineError(
            f"{repo} has uncommitted changes to tracked files: commit them, or pass --force "
            "(recorded as dirty: true)"
        )
    return git


def assemble(
    plan: Plan, out: Path, records: list[dict[str, Any]], pipeline: dict[str, Any]
) -> Path:
    """The output file: the distilled file with the stages' and the pipeline's record added
    to its provenance, checked against the contract."""
    final = out / plan.output
    copy_with_provenance(
        out / plan.distill.name / plan.output, final, {"stages": records, "pipeline": pipeline}
    )
    load_policy(final)
    return final


def run_pipeline(
    plan: Plan, out: Path, repo: Path, lock: Path, force: bool = False, bundle: bool = False
) -> Path:
    """Run every step not yet finished into ``out``; the output file's path."""
    if bundle and (plan.bundle is None or plan.scale != 1.0):
        raise PipelineError("--bundle needs the pipeline file's bundle: path and --steps-scale 1")
    if not lock.is_file():
        raise PipelineError(f"{lock}: no such file (the requirements.lock to record)")
    git = checked_git(repo, force)
    out.mkdir(parents=True, exist_ok=True)
    records = [run_stage(s, i + 1, out, git) for i, s in enumerate(plan.stages)]
    records.append(run_distill(plan, out, git))
    pipeline = {
        "file": _rel(plan.path),
        "sha256": file_sha256(plan.path),
        "steps_scale": plan.scale,
        "git": git,
        **environment(lock),
        "by": "doggo_sim.learning.pipeline",
    }
    final = assemble(plan, out, records, pipeline)
    print(f"pipeline: wrote {final}", flush=True)
    if bundle and plan.bundle is not None:
        shutil.copy2(final, plan.bundle)
        print(f"pipeline: bundled as {plan.bundle}", flush=True)
    return final


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pipeline", description=__doc__.split("\n\n")[0])
    ap.add_argument("--pipeline", type=Path, default=DEFAULT_PIPELINE, help="pipeline file")
    cli.add_output_dir(ap, "--out-dir", Path("runs") / "pipeline", "where every step writes")
    ap.add_argument(
        "--steps-scale",
        type=float,
        default=1.0,
        help="0 < X <= 1: scale every stage's steps and distill's work (a smoke run)",
    )
    ap.add_argument(
        "--force", action="store_true", help="run on a dirty git tree (recorded as dirty: true)"
    )
    ap.add_argument("--repo", type=Path, default=ROOT, help="the git checkout to record")
    ap.add_argument(
        "--lock", type=Path, default=ROOT / "requirements.lock", help="the lock file to record"
    )
    ap.add_argument("--bundle", action="store_true", help="copy the result to bundle: (scale 1)")
    ap.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    return ap


@cli.exits_2_on_bad_input("pipeline")
def main(argv: list[str] | None = None) -> int:
    """Console entry point ``pipeline``: bad input or a refused start exits 2 in one line."""
    args = _parser().parse_args(argv)
    try:
        plan = load_plan(args.pipeline, args.steps_scale)
        if args.dry_run:
            for s in plan.stages:
                print(shlex.join(train_command(s, args.out_dir, False)))
            print(shlex.join(distill_command(plan.distill, args.out_dir, plan.output)))
            return 0
        run_pipeline(plan, args.out_dir, args.repo, args.lock, args.force, args.bundle)
    except PipelineError as exc:
        print(f"pipeline: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
