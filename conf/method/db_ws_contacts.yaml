# Ablation: the paper's DB-WS with one of mcmr's parts switched on: planted feet held on the scaled floor, without sliding (B2).
defaults:
  - db_ws
  - _self_

name: db_ws_contacts
label: DB-WS+contacts
contacts: true
