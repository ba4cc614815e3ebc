"""Physics only, no I/O: geometry, air spring, MR damper and its inverse, the plant."""
