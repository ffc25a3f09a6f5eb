"""The radar signal chain: configuration, raw ADC parsing, RadarHD BEV preprocessing, CFAR, BEV geometry."""
