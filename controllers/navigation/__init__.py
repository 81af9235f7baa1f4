"""On-board navigation: GNSS fixes in, state and acceleration estimates with covariances out."""
