# @package data
# Building 3: train on its 'known' folder (only building 1 has train/; shared trajectories are split by data.test_fraction).
buildings: [3]
fit_splits: [known]
