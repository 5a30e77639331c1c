"""Micro-CT processing: preprocessing, mask, thresholds, segmentation, tessellation."""
