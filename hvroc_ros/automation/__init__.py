"""The HVROC automation."""
