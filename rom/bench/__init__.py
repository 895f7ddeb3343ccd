"""The reduced model against the FE, side by side (``pennate bench rom``): speed, where a step's
time goes, trust."""
