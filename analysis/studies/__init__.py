"""Studies beyond the main job (``pennate study``): parameter sweeps and force inference."""
