# @package _global_
# Stress variant (experiment=stress): B at 2.0x instead of A
target:
  scales: [1.0, 2.0]
