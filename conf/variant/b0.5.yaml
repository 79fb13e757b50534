# @package _global_
# Stress variant (experiment=stress): B at 0.5x instead of A
target:
  scales: [1.0, 0.5]
