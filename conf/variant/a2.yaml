# @package _global_
# Stress variant (experiment=stress): A at 2.0x
target:
  scales: [2.0, 1.0]
