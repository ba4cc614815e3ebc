"""Multi-run studies built on the simulator: the clairvoyant bound of a case, ...

A study runs the tick kernels many times (or, for the bound, differentiates through them)
and returns a result object; the command line prints it.
"""
