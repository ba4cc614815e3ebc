"""Implementations of the HAL contract: sim, speedgoat (UDP), can, opa549, serial."""
