# Three people from files: the high-five pair (CMU 20_11 + 21_11) and, 3 m to the side, subject
# A of the handshake (CMU 18_01) cut to the same 232 frames. Two trials placed side by side:
# the third person does not interact with the pair (scaling and N-character tests, reports).
defaults:
  - high_five
  - _self_

name: trio
characters:
  - name: A
    file: cmu_cgspeed_mb2010/20_11.bvh
  - name: B
    file: cmu_cgspeed_mb2010/21_11.bvh
  - name: C
    file: cmu_cgspeed_mb2010/18_01.bvh
    stop: 232
    offset: [3.0, 0.0, 0.0]
