# @package _global_
# Time per frame against the number of frames: high_five looped with its reverse (the motion
# stays continuous) to 250..2000 frames, distance-based mesh without and with stiffness.
experiment_name: frames_sweep
target:
  scales: [2.0, 1.0]
hydra:
  sweep:
    dir: outputs/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      sequence: high_five,threat
      method: db_wos,db_ws
      sequence.loop_to: 250,500,1000,2000
