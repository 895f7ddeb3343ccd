"""What the runs show: the results loader, Spearman correlations at the RoIs, the paper's
claims tested, the reduced model's accuracy against the FE."""
