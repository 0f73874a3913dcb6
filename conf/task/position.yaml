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
local_weight: 0.0    # λ: weight of the local displacement MSE over local_horizon steps (0: the paper's loss alone)
local_horizon: 50    # steps (0.5 s at 100 Hz)
