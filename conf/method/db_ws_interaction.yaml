# Ablation: the paper's DB-WS with one of mcmr's parts switched on: source contacts between characters kept (B4b).
defaults:
  - db_ws
  - _self_

name: db_ws_interaction
label: DB-WS+interaction
interaction_contacts: true
interaction_weight: 100.0
