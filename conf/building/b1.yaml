# @package data
# Building 1: train on its 'train' folder.
buildings: [1]
fit_splits: [train]
