"""Chapter 2: occupancy grid mapping on higher-order factor graphs."""
