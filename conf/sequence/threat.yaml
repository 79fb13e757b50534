# CMU trial pair 22_20 (subject A) + 23_20 (subject B): "violence - A picks up a high stool,
# threatens to strike B" (the stool is not in the data). 376 frames at 120 fps after the T-pose
# row; resampled to 60 fps -> 188 frames. A whole-body proximity interaction (the paper's
# "complex"): A advances on a low, cowering B; A's knee comes within 0.12 m of B's knee; A's
# hands rise over B; no hand contact. Other actors (subjects 22, 23), their own skeletons.
defaults:
  - high_five
  - _self_

name: threat
kind: complex
characters:
  - name: A
    file: cmu_cgspeed_mb2010/22_20.bvh
  - name: B
    file: cmu_cgspeed_mb2010/23_20.bvh
contact: [RightLeg, RightLeg]  # the closest approach (0.12 m, frame 115 at 60 fps): the knees
