# mcmr's method: knees and elbows weighted like the other limb joints. The paper makes them
# loose (0.1) so that a scaled character can fold there; with scale-consistent Laplacian
# targets nothing needs to fold, and a loose knee is where a giant crouches to meet a
# grounded partner (high_five 2.0x: 8% of knee samples flexed > 30 deg more than the source
# with loose knees, 0% with these weights; docs/method.md).
weights:
  stiff: 10.0
  normal: 1.0
  loose: 1.0
