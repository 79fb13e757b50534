# Ablation: the paper's DB-WS with one of mcmr's parts switched on: each leg's hip-to-ankle
# distance (its knee flexion) held at the source's, scaled with the character.
defaults:
  - db_ws
  - _self_

name: db_ws_legs
label: DB-WS+legs
leg_weight: 1.0
