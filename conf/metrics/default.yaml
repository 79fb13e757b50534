# Quality-metric thresholds (metres, seconds) and capsule radii: the schema's
# (mcmr.experiments.config.MetricsConfig, defaults from mcmr.metrics.quality.MetricsSpec:
# interaction 0.3, contact 0.2, penetration 0.01, planted speed 0.2 m/s and height 0.1 m,
# approach 0.25; capsule_radius empty: the skeleton config's). Override any, e.g.
# metrics.contact_threshold=0.15.
{}
