# Test on subjects seen in training (the known/ folder).
# @package data
test_splits: [known]
