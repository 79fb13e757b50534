# Weights of the stiffness classes, the paper's: stiff 10, normal 1, loose 0.1 (the schema's,
# mcmr.model.stiffness.PAPER_WEIGHTS). A value may be a number or a per-axis list [x, y, z].
# Used by the methods with stiffness (srp_ws, db_ws).
{}
