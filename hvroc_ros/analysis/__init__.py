"""Offline analysis of recorded sessions: trial segmentation, metrics, figures."""
