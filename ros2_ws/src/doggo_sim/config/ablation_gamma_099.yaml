# scratch.yaml with the discount at 0.99 instead of 0.8, all else equal: one of the ablations of
# docs/training.md, "The paper's reward and the ablations".
extends: scratch.yaml
sac:
  gamma: 0.99
