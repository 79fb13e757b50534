name: scmr
label: SCMR
mesh: none          # delaunay | knn | none (no interaction mesh: single-character baseline)
stiffness: false
