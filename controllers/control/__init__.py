"""Guidance and control: the NMPC on the identified model, its optimal control problem and compile cache."""
