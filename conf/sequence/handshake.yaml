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
# The CMU capture has no fingers: at the handshake the wrists are 0.38 m apart at their closest
# (finger end sites 0.23 m; shared/data/mocap/SOURCES.md), so the default 0.3 m / 0.2 m
# thresholds would find no interaction. This trial's own thresholds (metres):
interaction_threshold: 0.45
contact_threshold: 0.45
loop_to: null         # frames: play the trial forward and backward to this length (scaling studies)
