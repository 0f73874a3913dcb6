# Test on subjects never seen in training (the unknown/ folder).
# @package data
test_splits: [unknown]
