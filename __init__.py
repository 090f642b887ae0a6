from .simplex_addon import register, unregister  # noqa: F401  (Blender needs __init__.py beside the manifest)
