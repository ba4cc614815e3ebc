"""Estimator, reference model and controllers: pure kernels, shared by daemon and simulator."""
