# @package _global_
# The distance-based mesh's neighbour count N = 4..20, without and with stiffness, A at 2.0x.
experiment_name: neighbor_sweep
target:
  scales: [2.0, 1.0]
hydra:
  sweep:
    dir: outputs/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      sequence: high_five,handshake,threat
      method: db_wos,db_ws
      mesh.n_neighbors: range(4,21)
