"""The held-out acceptance of a policy file against LEVEL: ``doggo_sim.experiments.acceptance``
(installed as ``ros2 run doggo_sim acceptance``), kept here under its old name.

    . scripts/env.sh && python bench/policy_acceptance.py [--policy FILE] [--delays 0,1,2,3]
        [--seeds 7001,7002,7003] [--duration-s 30] [--hold-s 120] [--json OUT]
"""

from doggo_sim.experiments.acceptance import main

if __name__ == "__main__":
    raise SystemExit(main())
