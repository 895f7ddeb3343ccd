"""Backwards: from measured strains or pressure to the force (``pennate infer``)."""
