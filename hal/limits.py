"""The limits every backend and the host hold whatever a configuration says."""

#: Hard ceiling of the damper current [A]: the watchdog clamps to it and every amplifier
#: driver clips to it, whatever ``watchdog.i_max_a`` says.
I_MAX_HARD_LIMIT_A = 2.0
