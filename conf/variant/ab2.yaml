# @package _global_
# Stress variant (experiment=stress): both at 2.0x
target:
  scales: [2.0, 2.0]
