# scratch.yaml without its swing shaping term (env.swing_weight 0), all else equal: one of the
# ablations of docs/training.md, "The paper's reward and the ablations".
extends: scratch.yaml
env:
  swing_weight: 0.0
