"""Memory node: the knowledge K_t (observations, evidence, results, verifications) and recall."""
