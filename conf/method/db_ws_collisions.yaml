# Ablation: the paper's DB-WS with one of mcmr's parts switched on: no capsule inside another character's (B4).
defaults:
  - db_ws
  - _self_

name: db_ws_collisions
label: DB-WS+collisions
collisions: true
