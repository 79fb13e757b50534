# Interaction mesh parameters (schema mcmr.experiments.config.MeshConfig: n_neighbors 12, the
# paper's N; 16 for complex interactions). Which kind (delaunay | knn) is the method's choice.
{}
