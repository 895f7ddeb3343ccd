"""The figures: the paper's, the reduced model's, the studies'; one style."""
