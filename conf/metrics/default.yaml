# Quality-metric thresholds (metres, seconds).
interaction_threshold: 0.3   # cross-character joint pairs closer than this in the source count
contact_threshold: 0.2       # end-effector pairs closer than this are in contact
penetration_depth: 0.01      # capsule overlap that makes a frame count as penetrating
planted_speed: 0.2           # a source foot slower than this (m/s, horizontal)...
planted_height: 0.1          # ...and lower than this above the floor is planted
approach_threshold: 0.25     # end-effector pairs this close in the source: checked at their closest approach
# Capsule radii per bone class (metres) the penetration metrics measure with; empty: the
# skeleton config's (skeleton.capsule_radius, what the method keeps apart).
capsule_radius: {}
