# Ablation: the paper's DB-WS with one of mcmr's parts switched on: no joint below the floor (B3).
defaults:
  - db_ws
  - _self_

name: db_ws_floor
label: DB-WS+floor
floor: true
