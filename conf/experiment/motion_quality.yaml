# @package _global_
# Motion an animator would keep (beyond the paper): the paper's four methods, SCMR and mcmr's
# method on every sequence, A at 2.0x and 0.5x, with the ablation that switches mcmr's parts
# on one at a time over DB-WS, and the two choices for edges between characters.
# Run: mcmr run -m experiment=motion_quality   (then: mcmr report outputs/motion_quality/<time>)
experiment_name: motion_quality
hydra:
  sweep:
    dir: outputs/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      sequence: high_five,handshake,threat
      target.scales: "[2.0,1.0],[0.5,1.0]"
      method: srp_wos,srp_ws,db_wos,db_ws,scmr,mcmr,mcmr_cross_mean,db_ws_scaled,db_ws_contacts,db_ws_floor,db_ws_collisions,db_ws_interaction,db_ws_legs
