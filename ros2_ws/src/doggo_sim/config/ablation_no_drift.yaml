# scratch.yaml without its drift shaping term (env.drift_weight 0), all else equal: one of the
# ablations of docs/training.md, "The paper's reward and the ablations".
extends: scratch.yaml
env:
  drift_weight: 0.0
