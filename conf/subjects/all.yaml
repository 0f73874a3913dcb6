# Test on both known and unknown subjects.
# @package data
test_splits: [known, unknown]
