name: db_wos
label: DB-WOS
mesh: knn          # delaunay | knn | none (no interaction mesh: single-character baseline)
stiffness: false
