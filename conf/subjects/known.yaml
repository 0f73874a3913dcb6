# @package data
# Test on subjects seen in training (the known/ folder).
test_splits: [known]
