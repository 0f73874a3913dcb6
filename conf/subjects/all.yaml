# @package data
# Test on both known and unknown subjects.
test_splits: [known, unknown]
