# @package _global_
# Stress variant (experiment=stress): A at 2.0x, B at 0.5x
target:
  scales: [2.0, 0.5]
