# Train the Brossard et al. gyro denoiser on orientation increments (Huber, δ = 0.005 rad,
# (L_16 + ½ L_32) / δ²). Paper: Adam, lr 0.01, weight decay 0.1; AdamW here so that the decay is
# decoupled from the loss scale (it shrinks C_ω towards I, see the model). Use with
# model=gyro_denoiser, and training windows longer than the receptive field of 511 samples
# (data.window ≥ 1000 recommended; the default 400 sees mostly padding).
_target_: idol_lightning.modules.gyro_denoising_module.GyroDenoisingModule
net: ${model}
optimizer:
  _target_: torch.optim.AdamW
  _partial_: true
  lr: 1.0e-2
  weight_decay: 0.1
scheduler: null
increment_steps: 16        # j (a power of two); the second term uses 2j at half weight
huber_delta: 0.005         # rad
rate_hz: 100.0             # sample rate of the training windows (dt = 1 / rate_hz)
normalisation_batches: 50  # training batches used to fit the input mean / std at train start
