# @package _global_
# Stress variant (experiment=stress): A at 0.5x, B lying on the floor (turned a quarter about the
# horizontal X axis through its root on every frame, its lowest point on the floor)
target:
  scales: [0.5, 1.0]
sequence:
  variant:
    lying: true
