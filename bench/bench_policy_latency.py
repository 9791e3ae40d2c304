"""One-observation inference latency of a policy file (p50 / p99), single-threaded torch.

    .venv/bin/python bench/bench_policy_latency.py [--policy FILE] [--iterations N]

Default policy: the bundled one if it exists, else a freshly exported random
DeterministicActor.  Times ``LoadedPolicy.__call__`` (list in, list out: what the balance node
does per cycle) after a warm-up that is excluded.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "doggo_policy"))

from doggo_policy import contract, policy_file


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, default=None)
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=500)
    args = ap.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        path = args.policy or policy_file.bundled_policy_path()
        source = str(path)
        if args.policy is None and not path.is_file():
            torch.manual_seed(0)
            path = Path(tmp) / "random.pt"
            policy_file.save_policy(policy_file.DeterministicActor(), path, {"bench": "random"})
            source = "random DeterministicActor (no bundled policy)"
        policy = policy_file.load_policy(path)
        rng = np.random.default_rng(0)
        obs = rng.normal(size=(args.warmup + args.iterations, contract.OBSERVATION_SIZE))
        obs = obs.astype(np.float32)
        times = np.empty(args.iterations)
        for i in range(args.warmup):
            policy(obs[i])
        for i in range(args.iterations):
            t0 = time.perf_counter()
            policy(obs[args.warmup + i])
            times[i] = time.perf_counter() - t0
    us = times * 1e6
    print(
        f"policy: {source}; params {policy.metadata.get('parameters')}; torch {torch.__version__}, "
        f"1 thread; {args.iterations} iterations after {args.warmup} warm-up"
    )
    print(
        f"latency p50 {np.percentile(us, 50):.1f} us, p99 {np.percentile(us, 99):.1f} us, "
        f"max {us.max():.1f} us"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
