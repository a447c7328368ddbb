"""The mass-damper simulation."""
