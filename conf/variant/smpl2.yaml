# @package _global_
# Stress variant (experiment=stress): A at 2.0x as a 22-joint SMPL-like rig (no head end), Z-up metres, 30 fps
target:
  scales: [2.0, 1.0]
sequence:
  fps: 30
  variant:
    rig: smpl_like
    z_up_metres: true
