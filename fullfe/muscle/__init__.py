"""The muscle-tendon complex: its geometry and mesh, the model built from the configuration,
its outputs (force, RoI pressure and strains), their time history, the activation profiles."""
