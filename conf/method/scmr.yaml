name: scmr
label: SCMR
mesh: none  # delaunay | knn (default) | none: no interaction mesh (single-character baseline)
stiffness: false
