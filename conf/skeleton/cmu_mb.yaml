# The cgspeed "MotionBuilder-friendly" CMU skeleton (31 joints + 7 end sites per file).
# Kept: 19 joints + the head's end site = 20 solver joints per character. Extends `auto`
# (capsule radii, planted-foot thresholds); a file this config does not fit (its drop or
# end_sites name joints the file lacks) gets its skeleton inferred as with skeleton=auto.
defaults:
  - auto
  - _self_

name: cmu_mb
infer_joints: false
# Dropped with their subtrees: CMU did not capture fingers and thumbs.
drop: [LeftFingerBase, LThumb, RightFingerBase, RThumb]
# End sites kept (as <joint>_End): the top of the head.
end_sites: [Head]
# Joints with a zero OFFSET (LHipJoint, RHipJoint, LowerBack, Neck, *Shoulder) coincide with
# their parent and are merged into it.
merge_coincident: true
floor_height: 0.0
# Stiffness class of every kept joint (paper: spine and hips stiff, elbows and knees loose).
stiffness:
  Hips: stiff
  Spine: stiff
  Spine1: stiff
  Neck1: stiff
  Head: normal
  Head_End: normal
  LeftUpLeg: normal
  LeftLeg: loose        # knee
  LeftFoot: normal
  LeftToeBase: normal
  RightUpLeg: normal
  RightLeg: loose       # knee
  RightFoot: normal
  RightToeBase: normal
  LeftArm: normal
  LeftForeArm: loose    # elbow
  LeftHand: normal
  RightArm: normal
  RightForeArm: loose   # elbow
  RightHand: normal
# End effectors (used by the contact metrics).
end_effectors: [LeftHand, RightHand, LeftToeBase, RightToeBase, Head_End]
# Spine chain for the posture metrics, root first.
spine: [Hips, Spine, Spine1, Neck1, Head]
# Joints checked for foot skating.
feet: [LeftToeBase, RightToeBase]
# Planted feet of the source (thresholds: auto.yaml).
foot_contact:
  joints: [LeftFoot, LeftToeBase, RightFoot, RightToeBase]
# Joints whose flexion (angle between the bone into and the bone out of the joint) is measured;
# each must have exactly one child joint in the kept skeleton.
knees: [LeftLeg, RightLeg]
elbows: [LeftForeArm, RightForeArm]
# Capsule class of every bone (named by its child joint), for inter-character penetration.
bone_class:
  LeftUpLeg: pelvis
  RightUpLeg: pelvis
  LeftLeg: thigh
  RightLeg: thigh
  LeftFoot: shin
  RightFoot: shin
  LeftToeBase: foot
  RightToeBase: foot
  Spine: torso
  Spine1: torso
  Neck1: neck
  Head: neck
  Head_End: head
  LeftArm: shoulder
  RightArm: shoulder
  LeftForeArm: upper_arm
  RightForeArm: upper_arm
  LeftHand: forearm
  RightHand: forearm
