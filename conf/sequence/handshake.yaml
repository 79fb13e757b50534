# CMU trial pair 18_01 (subject A) + 19_01 (subject B): "walk, shake hands". 303 frames at 120 fps
# after the T-pose row; resampled to 60 fps -> 152 frames (paper's handshake: 110).
name: handshake
kind: simple
characters:
  - name: A
    file: cmu_cgspeed_mb2010/18_01.bvh
  - name: B
    file: cmu_cgspeed_mb2010/19_01.bvh
unit: 0.056444
drop_first_frame: true
start: 0
stop: null
fps: 60
contact: [RightHand, RightHand]
