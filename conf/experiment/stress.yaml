# @package _global_
# mcmr on captures it was not built on (beyond the paper): every shipped two-person clip
# (high_five, handshake, threat, the salsa excerpt) x every stress variant (conf/variant/: A at
# 0.25-4x, B scaled instead, both scaled, 30 and 120 fps, Z-up metres, the SMPL-like and
# lab-like rigs of A read with no skeleton config, the characters moved together until their
# capsules overlap, no scaling at all, B lying on the floor) x mcmr and DB-WS (for the time ratio).
# Run: mcmr run -m experiment=stress   (then: mcmr report outputs/stress/<time>)
experiment_name: stress
hydra:
  sweep:
    dir: outputs/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      sequence: high_five,handshake,threat,salsa
      +variant: a0.25,a0.5,a1,a2,a3,a4,b2,b0.5,ab2,ab_mixed,fps30,fps120,zup,smpl2,smpl0.5,lab2,lab0.5,close2,close0.5,lying1,lying2,lying0.5
      method: mcmr,db_ws
