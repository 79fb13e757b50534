# @package _global_
# Quality against scale: character A from 0.5x to 3.0x (B unchanged), every method incl. SCMR.
experiment_name: scale_sweep
hydra:
  sweep:
    dir: outputs/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      sequence: high_five,handshake,threat
      method: srp_wos,srp_ws,db_wos,db_ws,scmr
      target.scales: "[0.5,1.0],[0.75,1.0],[1.25,1.0],[1.5,1.0],[2.0,1.0],[2.5,1.0],[3.0,1.0]"
