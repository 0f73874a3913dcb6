# The real IDOL dataset (Zenodo record 4484093), downloaded by the user:
#   python train.py data=idol data.root=/path/to/idol
# (root must be given: a `???` would not override the inherited value in a merge, so null is used
# and the start-up check names the key.)
defaults:
  - sim
  - _self_
root: null
simulate: null
reader:              # merged over sim.yaml's reader (docs/data.md, "Assumptions about the real files")
  calibration_span_s: 60.0  # s: metadata "start"/"end" = calibration rotations in the first/last this many s
  level_world: false        # true: rotate orient/processedPos into the gravity-levelled world (the published,
                            # slightly tilted frame is the paper's); each trajectory's tilt is measured either way
  mag_frame: body           # body: iphoneMag in the phone frame | world: in iphoneOrient's world (rotated back)
  validation:
    long_gap: split         # a long gap (up to 15.8 s in the real files) cuts the file into pieces
    repeated_timestamps: drop
# A real dataset's site field is the user's to give (the Earth field where it was recorded, e.g.
# from the World Magnetic Model, or estimated from its undisturbed files: docs/methods.md), never
# the simulator's: without it, a recording that is only walked stops a per-recording calibration
# with a line naming the file and these two keys.
recording_calibration:
  site_field_uT: null
  site_inclination_deg: null
