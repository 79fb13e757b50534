# Any rig: the joints to keep and every body-part map inferred from each file's joint tree
# (mcmr/body/topology.py: tiny leaves such as finger ends and thumbs dropped by the length rule, zero
# offsets merged, the head's end site kept; trunk, legs, arms, knees, elbows and feet from the
# tree's shape). The inferred skeleton is logged; `mcmr sequence add` writes it as a config to
# edit. Other skeleton configs extend this one (defaults list) and name what they know.
name: auto
infer_joints: true
drop: []
end_sites: []
merge_coincident: true
floor_height: 0.0
stiffness: {}
end_effectors: []
spine: []
feet: []
knees: []
elbows: []
bone_class: {}
# Capsule radius per bone class (metres, a body at scale 1, scaled with the character): what
# method.collisions keeps apart, and what the penetration metrics measure with.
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
  hand: 0.03
# Planted feet of the source (method=mcmr holds them on the scaled floor): heights in metres
# above the joint's lowest height in the clip, horizontal speeds in m/s, with hysteresis
# (mcmr/model/footplants.py); a stance shorter than min_duration (seconds) is ignored.
foot_contact:
  joints: []
  height_on: 0.03
  height_off: 0.05
  speed_on: 0.3
  speed_off: 0.5
  min_duration: 0.05
