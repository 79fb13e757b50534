name: srp_wos
label: SRP-WOS
mesh: delaunay          # delaunay | knn | none (no interaction mesh: single-character baseline)
stiffness: false
