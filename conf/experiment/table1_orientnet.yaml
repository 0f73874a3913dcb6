# @package _global_
# Table 1 (paper): OrientNet trained and tested in one building; pick it with building=b1|b2|b3.
#   python train.py -m +experiment=table1_orientnet building=b1,b2,b3
defaults:
  - override /building: b1
  - override /subjects: known
task_name: table1_orientnet
tags: [orientnet, table1]
