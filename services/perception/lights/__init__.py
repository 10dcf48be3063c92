"""Traffic-light recognition from the front camera: junction gating, map-projected ROI, a small CNN."""
