# Building 1: train on its 'train' folder.
# @package data
buildings: [1]
fit_splits: [train]
