# @package _global_
# The stress corpus's three-person case (experiment=stress has the two-person clips): the trio
# (the high-five pair and, 3 m away, a third person) at [2.0, 1.0, 0.5], mcmr and DB-WS.
experiment_name: stress_trio
hydra:
  sweep:
    dir: outputs/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      sequence: trio
      target.scales: "[2.0,1.0,0.5]"
      method: mcmr,db_ws
