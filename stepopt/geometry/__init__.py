"""Planar geometry: SE(2) poses, footprint rectangles, obstacle shapes, distances."""
