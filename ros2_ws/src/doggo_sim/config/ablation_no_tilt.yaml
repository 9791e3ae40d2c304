# scratch.yaml without its tilt shaping term (env.tilt_weight 0), all else equal: one of the
# ablations of docs/training.md, "The paper's reward and the ablations".
extends: scratch.yaml
env:
  tilt_weight: 0.0
