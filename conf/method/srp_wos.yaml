name: srp_wos
label: SRP-WOS
mesh: delaunay  # delaunay | knn (default) | none: no interaction mesh (single-character baseline)
stiffness: false
