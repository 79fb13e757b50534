"""Reports of sweeps: collect job directories into tables (pandas) and figures (matplotlib)."""
