name: srp_ws
label: SRP-WS
mesh: delaunay  # delaunay | knn (default) | none: no interaction mesh (single-character baseline)
