# @package _global_
# The high-five trial (see high_five.yaml) with subject A read from CMU's own ASF/AMC files
# instead of the cgspeed BVH; B stays the cgspeed BVH. The BVH has a T-pose row 0 that the
# sequence drops (drop_first_frame: true); the AMC has none, so A keeps its row 0
# (drop_first_frame: false) and both give the same 232 motion frames (116 at 60 fps).
# A's ASF bone names are renamed to the cgspeed names (the same map as mcmr.io.asf.CMU_ASF_TO_MB:
# a joint sits at its bone's start, so thorax -> Spine1 and lowerneck -> Neck, the thorax's end).
# cgspeed gives the thorax no length (Neck coincides with Spine1 there); the ASF keeps it, so A
# keeps Neck as a joint (21 joints: the cgspeed 20 + Neck; the clavicle starts, at the same
# point, are merged into it: `attach`); the `skeleton:` entries below give Neck its classes
# (added to the selected skeleton config, cmu_mb, which has no Neck joint; BVH characters are
# unaffected). A's upper body is about 0.13 m higher above Spine1 than in the cgspeed conversion.
defaults:
  - high_five@sequence
  - _self_

sequence:
  name: high_five_asf
  characters:
    - name: A
      file: cmu_asf_amc/20_11.amc
      drop_first_frame: false
      rename:
        root: Hips
        lhipjoint: LHipJoint
        lfemur: LeftUpLeg
        ltibia: LeftLeg
        lfoot: LeftFoot
        ltoes: LeftToeBase
        rhipjoint: RHipJoint
        rfemur: RightUpLeg
        rtibia: RightLeg
        rfoot: RightFoot
        rtoes: RightToeBase
        lowerback: LowerBack
        upperback: Spine
        thorax: Spine1
        lowerneck: Neck
        upperneck: Neck1
        head: Head
        lclavicle: LeftShoulder
        lhumerus: LeftArm
        lradius: LeftForeArm
        lwrist: LeftHand
        lhand: LeftFingerBase
        lfingers: LeftHandIndex1
        lthumb: LThumb
        rclavicle: RightShoulder
        rhumerus: RightArm
        rradius: RightForeArm
        rwrist: RightHand
        rhand: RightFingerBase
        rfingers: RightHandIndex1
        rthumb: RThumb
      attach: {LeftShoulder: Neck, RightShoulder: Neck}
    - name: B
      file: cmu_cgspeed_mb2010/21_11.bvh

# Merged into the skeleton config (this file is in the global package for that): the thorax bone.
skeleton:
  stiffness:
    Neck: stiff   # Spine1 -> Neck, the thorax: part of the spine
  bone_class:
    Neck: torso
