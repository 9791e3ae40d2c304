#!/usr/bin/env bash
# The main job: the closed loop of the simulation over DDS, as separate ROS 2 processes.
#
#   scripts/run_main.sh [--duration-s S] [--delta-deg-s DEG_S] [--epsilon-deg DEG] [--seed N]
#                       [--policy FILE] [--json FILE] [--engine pybullet|mujoco] [--keep-logs]
#
# (the flags of doggo_sim's offline tools; or the env vars DURATION_S, DELTA_DEG_S, EPSILON_DEG,
# SEED, POLICY, RESULT_JSON, ENGINE).  Defaults: 30 s of sim time at delta 100 deg/s, epsilon 90
# deg, seed 0, the bundled policy, the PyBullet engine (sim_node's ROS parameter engine; the
# in-process reference runs use the same engine).  Runs scripts/setup.sh (idempotent), then starts from the colcon
# install space, exactly as `ros2 run` would (scripts/ros2run PKG EXE), on a private ROS_DOMAIN_ID:
#   doggo_sim sim_node         lockstep, duration_s of sim time, the bench condition and seed
#   doggo_policy balance       the bundled policy (or --policy), lockstep, use_sim_time
#   doggo_policy tilt_monitor  summary JSON into a temp dir
# waits for sim_node to finish, stops the others with SIGINT and prints the bench and robot mean
# tilts and eta_PF measured over DDS, eta_CG against an in-process CG run of the same
# condition / seed / duration (doggo_sim.experiments.evaluate.run_one), and the in-process EG
# eta_PF for comparison.  --json writes all of it to FILE; --keep-logs keeps the nodes' logs
# (kept anyway after a failure).  Exits non-zero on any failure (2: an unknown flag or one
# without its value), and 3 when no trained policy is bundled.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
log() { printf '[run_main] %s\n' "$*" >&2; }
die() { log "ERROR: $*"; exit 1; }

DURATION_S=${DURATION_S:-30}
DELTA_DEG_S=${DELTA_DEG_S:-100}
EPSILON_DEG=${EPSILON_DEG:-90}
SEED=${SEED:-0}
POLICY=${POLICY:-}
RESULT_JSON=${RESULT_JSON:-}
ENGINE=${ENGINE:-pybullet}
KEEP_LOGS=0
while [ $# -gt 0 ]; do
  case "$1" in
    --duration-s|--delta-deg-s|--epsilon-deg|--seed|--policy|--json|--engine)
      [ $# -ge 2 ] || { echo "run_main: $1 needs a value (see --help)" >&2; exit 2; } ;;&
    --duration-s) DURATION_S=$2; shift 2 ;;
    --delta-deg-s) DELTA_DEG_S=$2; shift 2 ;;
    --epsilon-deg) EPSILON_DEG=$2; shift 2 ;;
    --seed) SEED=$2; shift 2 ;;
    --policy) POLICY=$2; shift 2 ;;
    --json) RESULT_JSON=$2; shift 2 ;;
    --engine) ENGINE=$2; shift 2 ;;
    --keep-logs) KEEP_LOGS=1; shift ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    --duration|--delta|--epsilon)
      echo "run_main: unknown argument '$1': the flags are --duration-s, --delta-deg-s," \
        "--epsilon-deg (see --help)" >&2
      exit 2 ;;
    *) echo "run_main: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
for v in "$DURATION_S" "$DELTA_DEG_S" "$EPSILON_DEG"; do
  [[ "$v" =~ ^[0-9]+([.][0-9]+)?$ ]] || die "not a non-negative number: '$v'"
done
[[ "$SEED" =~ ^[0-9]+$ ]] || die "seed must be a non-negative integer, got '$SEED'"
[[ "$ENGINE" =~ ^(pybullet|mujoco)$ ]] || { echo "run_main: unknown --engine '$ENGINE' (pybullet or mujoco)" >&2; exit 2; }
awk "BEGIN{exit !($DURATION_S > 0)}" || die "--duration-s must be > 0"

scripts/setup.sh
# shellcheck disable=SC1091
. scripts/env.sh

# The policy: the bundled one unless given.  No policy, no result (never a fake one).
if [ -z "$POLICY" ]; then
  POLICY=$(python -c 'from doggo_policy.policy_file import bundled_policy_path; print(bundled_policy_path())')
  if [ ! -f "$POLICY" ]; then
    log "no trained policy is bundled: $POLICY does not exist."
    log "Train one (ros2 run doggo_sim train) and bundle it, or pass --policy FILE."
    exit 3
  fi
fi
[ -f "$POLICY" ] || die "policy file $POLICY does not exist"
python - "$POLICY" <<'PY' || die "policy file $POLICY is not usable"
import sys
from doggo_policy.policy_file import PolicyFileError, load_policy
try:
    load_policy(sys.argv[1])
except PolicyFileError as exc:
    sys.exit(f"[run_main] {exc}")
PY

WORK=$(mktemp -d "${TMPDIR:-/tmp}/doggo_run_main.XXXXXX")
PIDS=()
HOLDER=""
STATUS=1
cleanup() {
  local rc=$?
  trap - EXIT INT TERM
  for pid in "${PIDS[@]}"; do kill -INT "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  done
  [ -n "$HOLDER" ] && { kill "$HOLDER" 2>/dev/null || true; wait "$HOLDER" 2>/dev/null || true; }
  if [ "$STATUS" -eq 0 ] && [ "$KEEP_LOGS" -eq 0 ]; then
    rm -rf "$WORK"
  else
    log "logs kept in $WORK"
  fi
  [ "$rc" -ne 0 ] || rc=$STATUS
  exit "$rc"
}
trap cleanup EXIT
trap 'log "interrupted"; exit 130' INT TERM

# A private ROS domain, held for the whole run (domain_coordinator: one bound port per id).
python -c '
import time
from domain_coordinator import domain_id
with domain_id() as d:
    print(d, flush=True)
    while True:
        time.sleep(3600)
' > "$WORK/domain" &
HOLDER=$!
for _ in $(seq 100); do [ -s "$WORK/domain" ] && break; sleep 0.05; done
[ -s "$WORK/domain" ] || die "could not reserve a ROS domain id"
ROS_DOMAIN_ID=$(head -n1 "$WORK/domain")
export ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST PYTHONUNBUFFERED=1
log "ROS_DOMAIN_ID=$ROS_DOMAIN_ID, policy $POLICY, delta=$DELTA_DEG_S deg/s eps=$EPSILON_DEG deg seed=$SEED, ${DURATION_S} s sim"

# recover_periods:=1: the first command is already the policy's, as in evaluate (no extra
# nominal periods at start); every other safety check of the node stays as it is.
scripts/ros2run doggo_policy balance --ros-args -p policy:="$POLICY" -p lockstep:=true \
  -p use_sim_time:=true -p recover_periods:=1 > "$WORK/balance.log" 2>&1 &
BALANCE=$!; PIDS+=("$BALANCE")
scripts/ros2run doggo_policy tilt_monitor --ros-args -p summary_json:="$WORK/tilt_monitor.json" \
  -p warmup_s:=0.0 > "$WORK/tilt_monitor.log" 2>&1 &
MONITOR=$!; PIDS+=("$MONITOR")
scripts/ros2run doggo_sim sim_node --ros-args -p lockstep:=true -p duration_s:="$DURATION_S" \
  -p delta_deg_s:="$DELTA_DEG_S" -p epsilon_deg:="$EPSILON_DEG" -p seed:="$SEED" \
  -p startup_timeout_s:=60.0 -p 'wait_for_nodes:=[balance,tilt_monitor]' -p engine:="$ENGINE" \
  -p summary_json:="$WORK/sim_node.json" > "$WORK/sim_node.log" 2>&1 &
SIM=$!; PIDS+=("$SIM")

# Wait for sim_node (bounded); the controller and the monitor must stay alive meanwhile.
LIMIT=$(awk "BEGIN{print int(120 + 2 * $DURATION_S)}")
START=$SECONDS
while kill -0 "$SIM" 2>/dev/null; do
  for pid in "$BALANCE" "$MONITOR"; do
    if ! kill -0 "$pid" 2>/dev/null; then
      tail -n 20 "$WORK/balance.log" "$WORK/tilt_monitor.log" >&2 || true
      die "a node exited before sim_node finished"
    fi
  done
  [ $((SECONDS - START)) -lt "$LIMIT" ] || die "sim_node still running after $LIMIT s"
  sleep 0.2
done
SIM_RC=0; wait "$SIM" || SIM_RC=$?
if [ "$SIM_RC" -ne 0 ]; then tail -n 30 "$WORK/sim_node.log" >&2; die "sim_node exited $SIM_RC"; fi
for pid in "$BALANCE" "$MONITOR"; do kill -INT "$pid" 2>/dev/null || true; done
for name in balance tilt_monitor; do
  pid=$BALANCE; [ "$name" = balance ] || pid=$MONITOR
  for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  rc=0; wait "$pid" || rc=$?
  if [ "$rc" -ne 0 ]; then tail -n 20 "$WORK/$name.log" >&2; die "$name exited $rc"; fi
done
PIDS=()
grep -h "summary:" "$WORK/sim_node.log" | sed 's/^/  /' >&2 || true

python - "$WORK" "$DELTA_DEG_S" "$EPSILON_DEG" "$SEED" "$DURATION_S" "$POLICY" "$RESULT_JSON" "$ENGINE" <<'PY'
import json, sys
from pathlib import Path

from doggo_sim.experiments.evaluate import RunSpec, run_one

work, delta, eps, seed, seconds, policy, out, engine = sys.argv[1:9]
delta, eps, seed, seconds = float(delta), float(eps), int(seed), float(seconds)
sim = json.loads((Path(work) / "sim_node.json").read_text())
tm_path = Path(work) / "tilt_monitor.json"
if not tm_path.is_file():
    sys.exit("[run_main] ERROR: tilt_monitor wrote no summary")
tm = json.loads(tm_path.read_text())
if not tm.get("pairs") or tm.get("eta_pf_percent") is None:
    sys.exit(f"[run_main] ERROR: tilt_monitor paired no samples: {tm}")
expected = round(seconds * 100)
if sim["periods"] != expected:
    sys.exit(f"[run_main] ERROR: sim_node ran {sim['periods']} periods, expected {expected}")
# In this process (a spawn pool cannot re-import a script read from stdin).
cg = run_one(RunSpec(delta, eps, "CG", seed, seconds, engine=engine))
eg = run_one(RunSpec(delta, eps, "EG", seed, seconds, policy=policy, engine=engine))
robot, bench = tm["mean_tilt_robot_deg"], tm["mean_tilt_bench_deg"]
eta_cg = 100.0 * (cg.mean_tilt_deg - robot) / cg.mean_tilt_deg if cg.mean_tilt_deg else None
fmt = lambda v, u: "n/a" if v is None else f"{v:8.3f} {u}"  # noqa: E731
print(f"condition delta={delta:g} deg/s epsilon={eps:g} deg seed={seed}, {seconds:g} s sim time on {engine} "
      f"({sim['periods']} lockstep periods at {sim['periods_per_s']:.0f}/s, "
      f"{sim['lockstep_timeouts']} timeouts, {sim['falls']} falls)")
print(f"  mean tilt bench (over DDS)       {fmt(bench, 'deg')}")
print(f"  mean tilt robot (over DDS)       {fmt(robot, 'deg')}")
print(f"  eta_PF over DDS                  {fmt(tm['eta_pf_percent'], '%')}")
print(f"  eta_CG (in-process CG {cg.mean_tilt_deg:.3f} deg)  {fmt(eta_cg, '%')}")
print(f"  eta_PF in-process EG (evaluate)  {fmt(eg.eta_pf, '%')}")
if sim["lockstep_timeouts"]:
    print(f"[run_main] WARNING: {sim['lockstep_timeouts']} lockstep timeouts", file=sys.stderr)
if out:
    doc = {"dds": {"tilt_monitor": tm, "sim_node": sim}, "eta_cg_percent": eta_cg,
           "in_process": {"CG": cg.__dict__, "EG": eg.__dict__}}
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(doc, indent=1, default=str) + "\n")
PY
STATUS=0
