"""The browser explorer (``pennate explore``, Dash): controls, views, the belly map, sessions."""
