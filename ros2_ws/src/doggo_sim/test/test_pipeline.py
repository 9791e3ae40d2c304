"""``pipeline``: the bundled file's chain as one command (doggo_sim/learning/pipeline.py).

The plan is checked against the committed configs and the bundled file's own record; the
whole chain runs end to end at a small scale (``--steps-scale``) from the install space's
executable, twice (the second run skips every finished step); the dirty-tree refusal runs
against a temporary git repository, not the shared checkout.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import platform
import subprocess
from pathlib import Path

import pytest
import yaml

from doggo_policy.policy_file import bundled_policy_path, config_hash, load_policy, read_metadata
from doggo_sim.learning import pipeline
from doggo_sim.learning.provenance import versions
from doggo_sim.learning.train_config import CONFIG_DIR, load_config

ROOT = Path(__file__).resolve().parents[4]
EXE = ROOT / "ros2_ws" / "install" / "doggo_sim" / "lib" / "doggo_sim" / "pipeline"
PIPELINE_FILE = CONFIG_DIR / "pipeline_bundled.yaml"
#: Stage 5 trains 60 steps, stage 1 300; distill one round of 12 updates on 3 episodes.
SCALE = 0.003
#: Where each stage of the bundled file ended (docs/training.md's stage table).
BUNDLED_TOTALS = [100_000, 125_000, 240_000, 315_000, 335_000]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _committed_stages() -> list[dict]:
    """The pipeline file's stages, read here with yaml, not by the module under test."""
    return yaml.safe_load(PIPELINE_FILE.read_text())["stages"]


def _committed_resolved(entry: dict) -> dict:
    overrides = {"total_steps": entry["total_steps"]} if "total_steps" in entry else {}
    return load_config(CONFIG_DIR / entry["config"], overrides).as_dict()


def test_plan_is_the_bundled_files_chain():
    """Stage totals, configs, starting points and distill settings: those of the bundled
    file's record."""
    prov = read_metadata(bundled_policy_path())["provenance"]
    recorded = [s for s in prov["stages"] if "steps" in s]
    plan = pipeline.load_plan(PIPELINE_FILE)
    assert [s.total_steps for s in plan.stages] == BUNDLED_TOTALS
    assert [s["steps"][1] for s in recorded] == BUNDLED_TOTALS
    for stage, rec in zip(plan.stages, recorded, strict=True):
        assert rec["config"].split()[0] == stage.config.name
    assert [s.init_from for s in plan.stages] == [None, "s1", "s2", "s3", "s4"]
    for entry, stage in zip(_committed_stages()[1:], plan.stages[1:], strict=True):
        assert stage.total_steps == load_config(CONFIG_DIR / entry["config"]).total_steps
    ran = json.loads(json.dumps(pipeline.asdict(plan.distill.settings)))
    assert ran == prov["distilled"]["settings"]
    assert plan.bundle == bundled_policy_path().resolve()


def test_steps_scale_scales_the_counts():
    plan = pipeline.load_plan(PIPELINE_FILE, SCALE)
    assert [s.total_steps for s in plan.stages] == [300, 376, 720, 944, 1004]
    assert [s.learning_starts for s in plan.stages] == [3] * 5
    d = plan.distill.settings
    assert (d.rounds, d.updates, d.ramp_episodes, d.sine_episodes, d.random_episodes) == (
        1,
        12,
        1,
        1,
        1,
    )
    assert d.ramp_seconds == 60.0  # durations are not counts
    for bad in (0.0, -0.5, 1.5):
        with pytest.raises(pipeline.PipelineError, match="steps-scale"):
            pipeline.load_plan(PIPELINE_FILE, bad)


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=True
    ).stdout.strip()


@pytest.fixture
def dirty_repo(tmp_path: Path) -> Path:
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    (repo / "a.txt").write_text("one\n")
    _git(repo, "add", "a.txt")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "a")
    (repo / "a.txt").write_text("two\n")
    return repo


def test_dirty_tree_is_refused_in_one_line(dirty_repo: Path, tmp_path: Path):
    out = tmp_path / "out"
    done = subprocess.run(
        [str(EXE), "--repo", str(dirty_repo), "--out-dir", str(out), "--steps-scale", "0.01"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pipeline: error:"), done.stderr
    assert "uncommitted changes" in lines[0] and "--force" in lines[0]
    assert "-m doggo_sim.learning.train" not in done.stdout
    assert not out.exists() or not any(out.iterdir())


def test_force_records_dirty(dirty_repo: Path, tmp_path: Path):
    git = pipeline.checked_git(dirty_repo, force=True)
    assert git == {"commit": _git(dirty_repo, "rev-parse", "HEAD"), "dirty": True}
    (dirty_repo / "a.txt").write_text("one\n")
    assert pipeline.checked_git(dirty_repo, force=False)["dirty"] is False
    with pytest.raises(pipeline.PipelineError, match="not a git checkout"):
        pipeline.checked_git(tmp_path / "nowhere", force=False)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("stages: []\ndistill: {}\noutput: x.pt\n", "non-empty list"),
        ("stagez: []\n", "unknown key"),
        (
            "stages: [{name: a, config: scratch.yaml}, {name: b, config: scratch.yaml}]\n"
            "distill: {name: c, from: a, policy: policy.pt}\noutput: x.pt\n",
            "starts from an earlier one",
        ),
        (
            "stages: [{name: a, config: scratch.yaml}]\n"
            "distill: {name: c, from: a, policy: policy.pt, settings: {rounds: 0}}\n"
            "output: x.pt\n",
            "must be > 0",
        ),
    ],
)
def test_bad_pipeline_file_exits_2(tmp_path: Path, capsys, text: str, message: str):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("scratch.yaml", str(CONFIG_DIR / "scratch.yaml")))
    code = pipeline.main(["--pipeline", str(bad), "--out-dir", str(tmp_path / "o"), "--force"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err


def test_bundle_only_at_full_scale(tmp_path: Path, capsys):
    argv = ["--out-dir", str(tmp_path / "o"), "--steps-scale", "0.5", "--force", "--bundle"]
    assert pipeline.main(argv) == 2
    assert "--bundle needs" in capsys.readouterr().err
    assert not (tmp_path / "o" / "s1").exists()


def _run(out: Path) -> subprocess.CompletedProcess:
    argv = [str(EXE), "--out-dir", str(out), "--steps-scale", str(SCALE), "--force"]
    return subprocess.run(argv, capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess, list[str]]:
    """The whole chain at SCALE (the shared checkout is dirty: --force), and the HEADs it may
    have recorded (other sessions commit meanwhile)."""
    out = tmp_path_factory.mktemp("pipeline")
    heads = [_git(ROOT, "rev-parse", "HEAD")]
    done = _run(out)
    heads.append(_git(ROOT, "rev-parse", "HEAD"))
    assert done.returncode == 0, done.stderr[-3000:]
    return out, done, heads


def _eval_rows(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "eval.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_smoke_prints_each_command_and_chains_the_checkpoints(smoke):
    out, done, _ = smoke
    commands = [ln for ln in done.stdout.splitlines() if ln.startswith("pipeline: s")]
    assert [ln.split(":")[1].strip() for ln in commands] == ["s1", "s2", "s3", "s4", "s5", "s6"]
    assert "--init-from" not in commands[0]
    for k in range(1, 5):
        assert f"--init-from {out / f's{k}'} " in commands[k]
    stages = load_policy(out / "doggo_balance.pt").metadata["provenance"]["stages"]
    for prev, cur in itertools.pairwise(stages[:5]):
        # The pipeline's record, the files on disk and train's own evaluations agree: stage k
        # started from stage k-1's last checkpoint.
        ck = out / prev["name"] / "checkpoints"
        assert cur["init_from"] == prev["name"]
        assert cur["init_checkpoint_sha256"] == prev["final_checkpoint_sha256"]
        assert prev["final_checkpoint_sha256"] == _sha(ck / "latest_model.zip")
        assert (
            cur["steps"][0]
            == prev["steps"][1]
            == json.loads((ck / "latest.json").read_text())["steps"]
        )
        first, last = _eval_rows(out / cur["name"])[0], _eval_rows(out / prev["name"])[-1]
        assert int(first["steps"]) == int(last["steps"]) == prev["steps"][1]
        assert first["eta_pf"] == last["eta_pf"]  # the copied actor, evaluated again
    assert stages[0]["steps"][0] == 0 and stages[0]["init_checkpoint_sha256"] is None


@pytest.mark.slow
def test_smoke_file_loads_and_records_every_stage(smoke):
    out, _, heads = smoke
    prov = load_policy(out / "doggo_balance.pt").metadata["provenance"]
    stages, plan = prov["stages"], pipeline.load_plan(PIPELINE_FILE, SCALE)
    assert [s["stage"] for s in stages] == [1, 2, 3, 4, 5, 6]
    for entry, rec, stage in zip(_committed_stages(), stages[:5], plan.stages, strict=True):
        resolved = _committed_resolved(entry)
        assert rec["config"] == f"ros2_ws/src/doggo_sim/config/{entry['config']}"
        assert rec["config_sha256"] == config_hash(resolved)
        assert rec["resolved_config"] == json.loads(json.dumps(resolved))
        assert rec["config_total_steps"] == resolved["total_steps"]
        assert rec["steps"][1] == stage.total_steps
        assert rec["seed"] == resolved["seed"] == 0
        assert rec["git"]["commit"] in heads
    assert [s["config_total_steps"] for s in stages[:5]] == BUNDLED_TOTALS
    distilled = stages[5]
    assert distilled["tool"] == "distill" and distilled["from"] == "s5"
    assert distilled["source_sha256"] == _sha(out / "s5" / "policy.pt")
    assert distilled["source_sha256"] == prov["distilled"]["source_sha256"]
    assert distilled["settings"]["rounds"] == 1 and distilled["settings"]["updates"] == 12
    run = prov["pipeline"]
    assert run["git"]["commit"] in heads and isinstance(run["git"]["dirty"], bool)
    assert run["python"] == platform.python_version()
    assert run["requirements_lock_sha256"] == _sha(ROOT / "requirements.lock")
    assert run["versions"] == versions()
    assert run["steps_scale"] == SCALE and run["sha256"] == _sha(PIPELINE_FILE)


@pytest.mark.slow
def test_second_run_skips_finished_stages(smoke):
    out, _, _ = smoke
    before = {p: p.stat().st_mtime_ns for p in out.glob("s*/checkpoints/latest_model.zip")}
    again = _run(out)
    assert again.returncode == 0, again.stderr[-2000:]
    skipped = [ln for ln in again.stdout.splitlines() if "finished, skipped" in ln]
    assert len(skipped) == 6, again.stdout
    assert "-m doggo_sim.learning" not in again.stdout
    assert {p: p.stat().st_mtime_ns for p in before} == before
    load_policy(out / "doggo_balance.pt")
