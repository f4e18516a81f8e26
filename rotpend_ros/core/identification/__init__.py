"""Identification of a rig's parameters from recorded runs.

The excitation experiments, trajectories, the regressor, the fit, validation, the YAML writer
and the study.
"""
