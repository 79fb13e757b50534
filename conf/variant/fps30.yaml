# @package _global_
# Stress variant (experiment=stress): A at 2.0x, the clip at 30 fps
target:
  scales: [2.0, 1.0]
sequence:
  fps: 30
