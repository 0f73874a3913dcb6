# @package data
# Building 2: train on its 'known' folder (only building 1 has train/; shared trajectories are split by data.test_fraction).
buildings: [2]
fit_splits: [known]
