# @package _global_
# Stress variant (experiment=stress): A at 0.5x as a 22-joint SMPL-like rig (no head end), Z-up metres, 30 fps
target:
  scales: [0.5, 1.0]
sequence:
  fps: 30
  variant:
    rig: smpl_like
    z_up_metres: true
