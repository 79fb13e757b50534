# @package _global_
# Stress variant (experiment=stress): no scaling (the identity), B lying on the floor (turned a quarter about the
# horizontal X axis through its root on every frame, its lowest point on the floor)
target:
  scales: [1.0, 1.0]
sequence:
  variant:
    lying: true
