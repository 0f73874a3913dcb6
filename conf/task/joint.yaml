# IDOL end to end (paper: "using these initialized weights, the position network is attached and then
# trained"): OrientNet + the differentiable EKF + the position net, from an OrientNet run and a position
# run, trained on orientation_weight × manifold NLL of the EKF state + position_weight × window MSE.
_target_: idol_lightning.modules.joint_module.JointModule
orientation_checkpoint: null   # required: an OrientNet run's checkpoint (task=orientation), <run>/checkpoints/epoch_*.ckpt
position_checkpoint: null      # required: a position run's checkpoint (+experiment=idol_position)
freeze_orientnet: false        # true: OrientNet fixed, only the position net learns (on the learned orientation)
orientation_weight: 1.0        # on the EKF state's manifold NLL (nats per step)
position_weight: 1.0           # on the window MSE (m²)
position_lr: 1.0e-3            # the position net's parameter group (paper)
orientnet_lr: 5.0e-4           # OrientNet's parameter group (its own training's lr)
optimizer:                     # the two groups' lr are set above
  _target_: torch.optim.Adam
  _partial_: true
  weight_decay: 0.0
scheduler: null
ekf: paper                     # paper: the paper's EKF (filters/orientation_ekf.py) | bias_gated: the tables'
                               # orientnet_ekf_bias filter (gyro-bias state + χ² gate), differentiable (filters/gyro_bias_ekf.py)
q_scale: 0.005                 # EKF process noise Q = q_scale·I₃, rad² per step (paper)
r_scale: 1.0                   # factor on OrientNet's covariance (paper: 1)
init_sigma: 1.0                # rad, the EKF prior's σ about the first OrientNet output
bias_walk: 1.0e-10             # bias_gated: bias random walk, (rad/s)² per step (orientnet_ekf_bias's)
bias_sigma: 0.02               # bias_gated: prior σ of the bias, rad/s (orientnet_ekf_bias's)
gate: 16.27                    # bias_gated: soft χ² gate (χ²₃ 99.9 %, orientnet_ekf_bias's); null: none
gate_softness: 0.1             # bias_gated: τ of the smooth gate (0: the kinked max(d²/g, 1) of the tables)
cov_scale: 1.0                 # factor on the EKF's P in the loss and outputs (Table 1's calibrate_sigma c²)
ekf_record: null               # a Table-1 tuning.json (outputs/table1/<preset>/building<k>/tuning.json): its
                               # q_scale, r_scale, cov_scale (and filter, where recorded) replace the values above
ekf_record_method: orientnet_ekf_bias   # whose record: the filter the position tables give IDOL
test_window: 2000              # samples per chained window at validation and test
