"""Virtual test benches and quarter-car / full-car studies built on the physics package."""
