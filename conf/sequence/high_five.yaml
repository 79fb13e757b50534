# CMU trial pair 20_11 (subject A) + 21_11 (subject B): "high-five, walk". 232 frames at 120 fps
# after the T-pose row; resampled to 60 fps -> 116 frames (paper's high-five: 110).
name: high_five
kind: simple  # the paper's interaction classes: simple (partial contact) or complex (whole body)
characters:
  - name: A
    file: cmu_cgspeed_mb2010/20_11.bvh
  - name: B
    file: cmu_cgspeed_mb2010/21_11.bvh
unit: 0.056444        # metres per file unit (CMU units; cm: 0.01, inch: 0.0254, m: 1)
up_axis: y            # the capture's up axis: y or z (read into +Y up)
handedness: right     # right | left (a left-handed capture is mirrored in x when read)
drop_first_frame: true  # row 0 is the converter's T-pose
start: 0              # file frames [start, stop) after dropping row 0
stop: null
fps: 60
contact: [RightHand, RightHand]  # joints of A and B that touch (the high-five)
loop_to: null         # frames: play the trial forward and backward to this length (scaling studies)
interaction_threshold: null  # metres; null: the metrics group's (this trial needs no other)
contact_threshold: null
