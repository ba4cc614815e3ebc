"""Implementations of the HAL contract: sim, udp (a Speedgoat target), can, opa549, serial."""
