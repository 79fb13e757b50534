# @package _global_
# Stress variant (experiment=stress): A at 0.25x
target:
  scales: [0.25, 1.0]
