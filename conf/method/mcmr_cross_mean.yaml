# mcmr with edges between characters scaled by the mean of their two growth factors (the
# alternative to 'one' compared in experiment=motion_quality; docs/method.md).
defaults:
  - mcmr
  - _self_

name: mcmr_cross_mean
label: MCMR (cross mean)
cross_scale: mean
