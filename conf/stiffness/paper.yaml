# Weights of the stiffness classes (paper: stiff 10, normal 1, loose 0.1). A value may be a
# number or a per-axis list [x, y, z]. Used by the methods with stiffness (srp_ws, db_ws).
weights:
  stiff: 10.0
  normal: 1.0
  loose: 0.1
