# The real IDOL dataset (Zenodo record 4484093), downloaded by the user:
#   python train.py data=idol data.root=/path/to/idol
# (root must be given: a `???` would not override the inherited value in a merge, so null is used
# and the start-up check names the key.)
defaults:
  - sim
  - _self_
root: null
simulate: null
# A real dataset's site field is the user's to give (the Earth field where it was recorded, e.g.
# from the World Magnetic Model, or estimated from its undisturbed files: docs/methods.md), never
# the simulator's: without it, a recording that is only walked stops a per-recording calibration
# with a line naming the file and these two keys.
recording_calibration:
  site_field_uT: null
  site_inclination_deg: null
