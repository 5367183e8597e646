"""Data the project generates itself: synthetic point-cloud demos (and, later, simulator demos)."""
