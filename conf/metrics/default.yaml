# Quality-metric thresholds (metres, seconds) and capsule radii per bone class (metres).
interaction_threshold: 0.3   # cross-character joint pairs closer than this in the source count
contact_threshold: 0.2       # end-effector pairs closer than this are in contact
penetration_depth: 0.01      # capsule overlap that makes a frame count as penetrating
planted_speed: 0.2           # a source foot slower than this (m/s, horizontal)...
planted_height: 0.1          # ...and lower than this above the floor is planted
capsule_radius:
  pelvis: 0.08
  thigh: 0.07
  shin: 0.05
  foot: 0.04
  torso: 0.12
  neck: 0.05
  head: 0.09
  shoulder: 0.05
  upper_arm: 0.045
  forearm: 0.035
