# @package _global_
# Stress variant (experiment=stress): no scaling at all: the clip must come back unchanged
target:
  scales: [1.0, 1.0]
