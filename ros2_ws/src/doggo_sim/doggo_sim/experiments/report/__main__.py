"""``python -m doggo_sim.experiments.report``."""

from doggo_sim.experiments.report.build import main

if __name__ == "__main__":  # not in the spawned workers, which import this as __mp_main__
    raise SystemExit(main())
