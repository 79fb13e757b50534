# Exact banded null-space solver (linear in frames); same settings as the reference.
kind: banded
morph_steps: 10          # k
w_acc: 0.2               # acceleration weight (paper 0.2), on per-frame differences in metres
acceleration: absolute   # absolute | relative (deviation from the source's acceleration)
acceleration_units: per_frame  # per_frame | per_second2
laplacian_target: previous_step  # previous_step | source  (see docs/method.md: deviation)
pin_weight: 0.01         # soft pull of every root to its height-scaled source trajectory
tol: 1.0e-6              # relative bone-length tolerance at the final step
max_iter: 100            # linearisations allowed at the final step
iters_per_step: 1        # linearisations at each intermediate morph step
backtrack: true          # shorten a linearisation step that raised the bone error
kkt_tol: 1.0e-5          # the final step must also be stationary (relative KKT residual)
split_groups: true      # solve characters no mesh edge connects as separate problems
window: null            # frames per temporal window for long sequences (null: full solve)
window_overlap: 20      # frames shared by consecutive windows (cross-faded)
n_jobs: 1               # parallel window solves (joblib); 1 = sequential
inexact_rtol: null      # intermediate morph steps solved to this residual by iterative solvers (schur)
fallback: true          # kind=auto: banded may take over where schur cannot solve (memory permitting)
