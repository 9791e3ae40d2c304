# The paper's reward alone: Eq. 2 (r = 1 - ||o_b - o_b'|| - k ||p_b - p_b'||, k = 0.01) with the
# paper's 5 % observation / action noise, and none of scratch.yaml's shaping terms. Everything
# else (SAC settings, curriculum, episode end at 0.3 m of drift) is scratch.yaml's. Run it and
# the ablations with `sweep` (docs/training.md, "The paper's reward and the ablations").
extends: scratch.yaml
env:
  tilt_weight: 0.0
  action_rate_weight: 0.0
  drift_weight: 0.0
  swing_weight: 0.0
