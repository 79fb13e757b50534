name: db_ws
label: DB-WS
mesh: knn          # delaunay | knn | none (no interaction mesh: single-character baseline)
stiffness: true
