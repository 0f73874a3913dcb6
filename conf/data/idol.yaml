# The real IDOL dataset (Zenodo record 4484093), downloaded by the user:
#   python train.py data=idol data.root=/path/to/idol
# (root must be given: a `???` would not override the inherited value in a merge, so null is used
# and the start-up check names the key.)
defaults:
  - sim
  - _self_
root: null
simulate: null
