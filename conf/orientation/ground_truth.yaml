# The ground-truth orientation q_gt rotates the IMU into the world frame (Table 4's upper bound).
_target_: idol_lightning.methods.orientation.sources.GroundTruthOrientation
