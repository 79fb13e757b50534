# CMU salsa couple, trial 01, subjects 60 (A, the taller) and 61 (B): the first 420 motion rows
# (7.0 s; shared/data/mocap SOURCES.md section 7). The files' header says 120 fps; the take is
# 60 fps (source_fps). They approach, then join hands (60's left wrist and 61's right wrist
# closer than 0.10 m from row 407, 0.042 m at row 416): sustained contact, touching hands whose
# capsules overlap in the source.
defaults:
  - high_five
  - _self_

name: salsa
kind: simple
characters:
  - name: A
    file: cmu_cgspeed_mb2010/60_01_excerpt.bvh
    source_fps: 60
  - name: B
    file: cmu_cgspeed_mb2010/61_01_excerpt.bvh
    source_fps: 60
fps: 60
contact: [LeftHand, RightHand]
