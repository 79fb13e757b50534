# mcmr's method: knees and elbows firmer than the paper's loose 0.1. The paper makes them loose
# so that a scaled character can fold there; with scale-consistent Laplacian targets nothing
# needs to fold, and a loose knee is where a giant crouches to meet a partner held on the floor
# (high_five 2.0x: 8% of knee samples flexed > 30 deg more than the source with 0.1, 0% with
# 3; handshake 2.0x: 26% with 1, 0% with 3; docs/method.md).
weights:   # stiff and normal as the paper's (mcmr.model.stiffness.PAPER_WEIGHTS)
  loose: 3.0
