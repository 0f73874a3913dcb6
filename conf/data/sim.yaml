# The embedded default: the simulator writes an IDOL-layout root on first use, read by the IDOL reader.
_target_: idol_lightning.data.datamodule.OrientationDataModule
root: ${paths.data_dir}/sim-${data.simulate.preset}-seed${data.simulate.seed}${idol.phones_suffix:${data.simulate.phones}}${idol.field_suffix:${data.simulate.field}}${idol.api_suffix:${data.simulate.api}}${idol.site_suffix:${data.simulate.site}}${idol.north_suffix:${data.simulate.north}}${idol.carry_suffix:${data.simulate.carry}}
dataset: idol
simulate:
  preset: mini       # tiny | mini | paper
  seed: 0
  phones: single     # single | per_subject | unseen (the unknown subjects' phone models unseen)
                     # | budget_android (each subject a unit of an LG Nexus 5-like phone); docs/data.md
  field: dipoles     # dipoles | structural: the buildings' magnetic field model (docs/data.md)
  api: vqf           # vqf | realistic: the phone's own orientation (iphoneOrient*), realistic = as poor as real phones
  site: default      # default (48–52 µT, 58–64°) | tyrex_room (40–45 µT, 55–61°): the Earth field's range
  north: random      # random (magnetic north at a random heading per building) | enu (north along world +y)
  carry: texting     # texting (screen up in front) | mixed (each recording one of the Tyrex motions)
                     # | phoning | ar | swinging | front_pocket | back_pocket | running_hand | running_pocket
buildings: [1]
fit_splits: [train]
test_splits: [known]
fit_trials: null
test_trials: null
test_fraction: 0.3
val_fraction: 0.2
window: 400          # samples (4 s at 100 Hz)
stride: 100          # a window every second: ~30 steps per epoch on mini building 1
batch_size: 64
num_workers: 0
pin_memory: false
sampling: random     # random: windows every `stride`, shuffled | stateful: consecutive windows per batch
                     # row, the LSTM state carried between batches (truncated BPTT, docs/methods.md)
seed: ${seed}        # the stateful order of each epoch
calibration: auto    # auto: calibration segments where marked, else all fit data | all | none
                     # | recording: each recording from its own readings (docs/methods.md)
recording_calibration:  # calibration=recording only (idol_lightning/calibration/per_recording.py)
  first_s: 20.0      # s, the first span of the online hard-iron estimate (doubled until it determines it)
  site_field_uT: 50.0         # the simulator's Earth field: 48–52 µT, inclination 58–64°; for
  site_inclination_deg: 61.0  # recordings that are only walked (no calibration rotations)
reader:
  extrinsic: idol    # idol | identity
  trim_jostle_s: 0.0
  trim_calibration: false
