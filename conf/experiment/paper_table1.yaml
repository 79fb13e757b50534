# @package _global_
# The paper's Table 1 (a, b, c) and Figure 4: every sequence x the four methods (+ the SCMR
# baseline for the figure), character A at 2.0x, times averaged over repeats as the paper did.
# Run: mcmr run -m experiment=paper_table1   (then: mcmr report outputs/paper_table1/<time>)
experiment_name: paper_table1
timing:
  repeats: 3
target:
  scales: [2.0, 1.0]
hydra:
  sweep:
    dir: outputs/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      sequence: high_five,handshake,threat
      method: srp_wos,srp_ws,db_wos,db_ws,scmr
