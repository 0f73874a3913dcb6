# Train IDOL's position net on world-frame IMU windows (paper: Adam, lr 1e-3, batch 64, ~20 epochs;
# sequence length 100 → 2000 by the curriculum callback, callbacks=position).
_target_: idol_lightning.modules.position_module.PositionModule
net: ${model}
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-3
  weight_decay: 0.0
scheduler: null
test_window: 2000    # samples per chained window at validation and test (paper: the final curriculum length)
# The local displacement term: + λ·MSE(x_{t+h} − x_t, x̂_{t+h} − x̂_t). Without it (local_weight: 0, the paper's
# loss alone, the default) the net's velocity keeps a sideways oscillation at the stride frequency, 30 cm on mini
# building 1 against the ground truth's 3 cm; λ = 30 (chosen on validation) removes it and lowers D-RTE, but its
# ATE is mixed (worse on unknown subjects and on the Nexus 5 recordings), so the default stays the paper's loss
# (docs/position.md, "Why IDOL's paths wiggle").
local_weight: 0.0    # λ (0: the paper's loss alone; 30 removes the wiggle)
local_horizon: 50    # h, steps (0.5 s at 100 Hz: about half a stride)
