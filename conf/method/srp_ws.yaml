name: srp_ws
label: SRP-WS
mesh: delaunay          # delaunay | knn | none (no interaction mesh: single-character baseline)
stiffness: true
