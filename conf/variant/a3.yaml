# @package _global_
# Stress variant (experiment=stress): A at 3.0x
target:
  scales: [3.0, 1.0]
