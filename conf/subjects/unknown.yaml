# @package data
# Test on subjects never seen in training (the unknown/ folder).
test_splits: [unknown]
