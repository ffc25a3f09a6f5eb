"""Evaluation: the RadarHD scoring protocol (metrics), the evaluate command's library side, bag replay scoring."""
