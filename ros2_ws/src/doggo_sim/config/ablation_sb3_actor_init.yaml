# scratch.yaml with SB3's own actor initialisation (sac.calm_init false: log std head and mean
# head as SB3 makes them) instead of the calm start, all else equal: one of the ablations of
# docs/training.md, "The paper's reward and the ablations".
extends: scratch.yaml
sac:
  calm_init: false
