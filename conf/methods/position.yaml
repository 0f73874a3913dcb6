# Position methods of Tables 2–4, run through one evaluation (idol_lightning.evaluation.tables). Each
# key is the method's row name. Every method starts from the ground truth's initial pose; its
# orientation source (conf/orientation/) rotates the IMU into the world frame. checkpoint: null is
# filled with the building's run of the method's model, found under <position-runs>/<runs>/ (runs:
# idol unless given; e.g. outputs/position/mini/ronin_resnet/); a learned source without a checkpoint
# takes the building's Table-1 OrientNet run (--orientation-runs). Every network was trained on the
# ground-truth orientation; the source is what it is given at test (paper Table 4).
pdr:                     # paper: 0.67 m per detected step, heading from the phone API
  _target_: idol_lightning.methods.position.pdr.PdrMethod
  orientation: &api
    _target_: idol_lightning.methods.orientation.sources.ApiOrientation
    align_s: 5.0         # s, the API's heading offset from the initial pose
  stride_m: 0.67         # m
  stride_model: fixed    # fixed | weinberg
  align_s: 10.0          # s of the ground-truth start used to fit the grip offset (walking vs device heading)
stationary:              # the reference of a small room: the estimate stays at the initial pose (no IMU)
  _target_: idol_lightning.methods.position.stationary.StationaryMethod
  orientation:
    _target_: idol_lightning.methods.orientation.sources.GroundTruthOrientation
idol_learned:            # IDOL: the position net on OrientNet + EKF orientation (the full system)
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  checkpoint: null
  orientation: &learned
    _target_: idol_lightning.methods.orientation.sources.LearnedOrientation
    variant: orientnet_ekf_bias
idol_api:                # the same position net on the phone's orientation, aligned at the start
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  checkpoint: null
  orientation:
    _target_: idol_lightning.methods.orientation.sources.ApiOrientation
    align_s: 5.0
idol_ground_truth:       # the same position net on the ground-truth orientation (the upper bound)
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  checkpoint: null
  orientation: &ground_truth
    _target_: idol_lightning.methods.orientation.sources.GroundTruthOrientation
pdr_learned:             # PDR with the heading of the learned orientation (real-phone table)
  _target_: idol_lightning.methods.position.pdr.PdrMethod
  orientation: *learned
  stride_m: 0.67
  stride_model: fixed
  align_s: 10.0
pdr_ground_truth:        # PDR with the ground-truth heading: its step counting and stride alone
  _target_: idol_lightning.methods.position.pdr.PdrMethod
  orientation: *ground_truth
  stride_m: 0.67
  stride_model: fixed
  align_s: 10.0
idol_joint:              # IDOL fine-tuned end to end (+experiment=idol_joint): its own OrientNet + EKF and position net
  _target_: idol_lightning.methods.position.joint.JointMethod
  runs: idol_joint       # its runs: outputs/position/PRESET/idol_joint/<building> (docs/position.md, joint fine-tuning)
  checkpoint: null       # a JointModule run's checkpoint

# The learned baselines (paper: all of them take the phone API's orientation; Table 4 swaps it for ours
# and for the ground truth). Each is trained by its experiment (conf/experiment/<runs>.yaml, `make position MODEL=<runs>`).
ionet_api:               # IONet (Chen et al. 2018): BiLSTM → polar displacement per window
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ionet
  orientation: *api
ronin_lstm_api:          # RoNIN-LSTM (Herath et al. 2020)
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ronin_lstm
  orientation: *api
ronin_lstm_learned:
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ronin_lstm
  orientation: *learned
ronin_lstm_ground_truth:
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ronin_lstm
  orientation: *ground_truth
ronin_tcn_api:           # RoNIN-TCN
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ronin_tcn
  orientation: *api
ronin_tcn_learned:
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ronin_tcn
  orientation: *learned
ronin_tcn_ground_truth:
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ronin_tcn
  orientation: *ground_truth
ronin_resnet_api:        # RoNIN-ResNet
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ronin_resnet
  orientation: *api
ronin_resnet_learned:
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ronin_resnet
  orientation: *learned
ronin_resnet_ground_truth:
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: ronin_resnet
  orientation: *ground_truth
tlio_api:                # TLIO (Liu et al. 2020): ResNet displacement + covariance fused by its stochastic-cloning EKF
  _target_: idol_lightning.methods.position.tlio.TlioMethod
  runs: tlio
  orientation: *api
  calibrate_nees: true   # the network's covariance scaled on the held-out training trajectory: mean NEES 2
tlio_learned:
  _target_: idol_lightning.methods.position.tlio.TlioMethod
  runs: tlio
  orientation: *learned
  calibrate_nees: true   # the network's covariance scaled on the held-out training trajectory: mean NEES 2
tlio_ground_truth:
  _target_: idol_lightning.methods.position.tlio.TlioMethod
  runs: tlio
  orientation: *ground_truth
  calibrate_nees: true   # the network's covariance scaled on the held-out training trajectory: mean NEES 2

# Ablation (make ablation-curriculum): the position net trained without the curriculum, at 2000 samples.
idol_fixed_length_ground_truth:
  _target_: idol_lightning.methods.position.learned.LearnedPositionMethod
  runs: idol_fixed_length
  orientation: *ground_truth
