# Brossard et al. 2020 gyro denoiser: causal dilated CNN on [a, ω] → ω̂ = C_ω ω + δω (6-axis).
# Paper layers: kernels (7,7,7,7,1), dilations (1,4,16,64,1), channels 16,32,64,128 → 3 (the 1×1
# output layer is implicit); receptive field 511 samples (5.1 s at 100 Hz).
_target_: idol_lightning.models.gyro_denoiser.GyroDenoiser
channels: [16, 32, 64, 128]
kernel_sizes: [7, 7, 7, 7]
dilations: [1, 4, 16, 64]
dropout: 0.1
correction_scale: 0.02   # rad/s per unit of network output (the last layer starts at zero)
bn_momentum: 0.1
