"""Evaluation: the RadarHD protocol (metrics), scoring RadarHD data (evaluate), bags (replay), the demo,
threshold calibration on validation, and pictures of scored frames (plots)."""
