# @package _global_
# Stress variant (experiment=stress): A at 2.0x, B moved toward A until their source capsules overlap
target:
  scales: [2.0, 1.0]
sequence:
  variant:
    approach: true
