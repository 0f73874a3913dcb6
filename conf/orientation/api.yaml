# The phone's own orientation (CoreMotion; the simulator's causal VQF), brought into the ground truth's
# frame by one heading offset fitted on the first align_s seconds (the initial pose every method gets).
# align_s: null fits it on the whole trajectory: an oracle, only for an explicitly named extra row.
_target_: idol_lightning.methods.orientation.sources.ApiOrientation
align_s: 5.0         # s
name: api
