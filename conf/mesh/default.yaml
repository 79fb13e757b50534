# Interaction mesh parameters. Which kind (delaunay | knn) is the method's choice.
n_neighbors: 12   # N of the distance-based mesh (paper: 12, 16 for complex interactions)
