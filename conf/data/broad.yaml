# BROAD (Laidig et al. 2021, CC-BY-4.0): real IMU with optical ground-truth orientation.
# Trials are chosen by their two-digit prefix; train on some, test on the others.
defaults:
  - sim
  - _self_
# Download the trials (NN_<name>.hdf5; Laidig et al. 2021, https://doi.org/10.3390/data6070072) and
# set BROAD_ROOT=/path/to/broad, or put (or link) them at <project>/data/broad (docs/data.md).
root: ${oc.env:BROAD_ROOT,${paths.data_dir}/broad}
dataset: broad
simulate: null
# No site field from the simulator for real recordings (give the lab's own; docs/methods.md).
recording_calibration:
  site_field_uT: null
  site_inclination_deg: null
buildings: [null]
fit_splits: []
test_splits: []
fit_trials: ["02", "07", "10", "15", "24", "30", "32"]
test_trials: ["05", "09", "12", "18", "27", "31", "35"]
val_fraction: 0.15
