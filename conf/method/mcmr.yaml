# mcmr's own method: the paper's DB-WS (distance-based mesh, stiffness) plus what an animator
# needs kept (docs/method.md, "mcmr's method"). Each part is its own switch.
defaults:
  - override /stiffness@_global_.stiffness: firm_limbs  # knees and elbows not loose

name: mcmr
# Each part is a Method field (mcmr.model.methods.Method, whose docstring says what it does);
# the ones not stated keep its defaults (slide_weight 1000, contact_distance 0.13, ...).
label: MCMR
laplacian: scaled_previous  # paper | scaled | scaled_previous: edges inside a character grow with it
contacts: true        # planted source feet held on the scaled floor, without sliding
floor: true           # no joint below the floor (inequality)
collisions: true      # no capsule of one character inside another's (inequality)
interaction_contacts: true  # end effectors touching in the source keep their source offset
interaction_weight: 100.0
lift: true            # no character above its scaled source height over the floor (inequality)
lift_height: 0.3      # ...on the frames where the lowest source joint is this close to the floor
touch: true           # bones touching in the source may stay as close as there (no collision row)
anchor_weight: 1.0    # an unscaled character away from the others stays its source (pull per joint)
leg_weight: 1.0       # each leg's hip-to-ankle distance (its knee flexion) kept, scaled: no squatting
curvature_after: 20   # a final step not converged in 20 linearisations goes on with SQP steps
merit: true           # steps backtracking would cut hard are judged by a merit function instead
pin_weight: 0.1       # roots held closer to their (height-scaled) source paths than solver's 0.01
