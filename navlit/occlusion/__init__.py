"""Chapter 4: the continuous occlusion model (cars as translucent ellipsoids)."""
