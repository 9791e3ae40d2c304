# scratch.yaml without its action_rate shaping term (env.action_rate_weight 0), all else equal: one of the
# ablations of docs/training.md, "The paper's reward and the ablations".
extends: scratch.yaml
env:
  action_rate_weight: 0.0
