# @package _global_
# Stress variant (experiment=stress): A at 0.5x
target:
  scales: [0.5, 1.0]
