# @package _global_
# Stress variant (experiment=stress): A at 2.0x, the files rewritten Z-up in metres
target:
  scales: [2.0, 1.0]
sequence:
  variant:
    z_up_metres: true
