# @package _global_
# Stress variant (experiment=stress): A at 0.5x, B moved toward A until their source capsules overlap
target:
  scales: [0.5, 1.0]
sequence:
  variant:
    approach: true
