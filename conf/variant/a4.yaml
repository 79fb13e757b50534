# @package _global_
# Stress variant (experiment=stress): A at 4.0x
target:
  scales: [4.0, 1.0]
