"""The property groups: the scene's Convert settings and each object's solver settings (with presets)."""
