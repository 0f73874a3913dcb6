# IDOL's orientation module: OrientNet + an EKF variant from an orientation checkpoint.
# checkpoint: null takes the best Table-1 OrientNet run of the trajectory's building under runs_dir
# (`make table1 PRESET=...` trains them); variant: an OrientNet method of conf/methods/orientation.yaml
# (orientnet | orientnet_ekf | orientnet_ekf_tuned | orientnet_ekf_bias), tuned on held-out training data.
_target_: idol_lightning.methods.orientation.sources.LearnedOrientation
checkpoint: null
variant: orientnet_ekf_bias
runs_dir: ${paths.log_dir}/table1/${oc.select:data.simulate.preset,idol}/orientnet
methods_config: null
name: learned
