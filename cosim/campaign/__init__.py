"""Campaigns: noise-robustness sweeps and Monte Carlo dispersions of a scenario, on one machine or a Dask cluster."""
