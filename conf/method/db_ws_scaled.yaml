# Ablation: the paper's DB-WS with one of mcmr's parts switched on: scale-consistent Laplacian targets (B1).
defaults:
  - db_ws
  - _self_

name: db_ws_scaled
label: DB-WS+scaled
laplacian: scaled_previous
