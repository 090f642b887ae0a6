"""The sidebar panels (Simplex, its task sub-panels, Topology) and the Object > Simplex menu."""
