"""Fakes of the hardware far ends, each running :class:`drivers.sim.SimulatedSeat`.

For tests and for commissioning without hardware (docs/design.md 10, ``fakes``):

- :mod:`drivers.fakes.target`: a Speedgoat-style target behind the UDP protocol
  (``seatctl fake-target``);
- :mod:`drivers.fakes.can_board`: the CAN amplifier board on a python-can bus;
- :mod:`drivers.fakes.serial_board`: the USB-serial DAC board on a pty pair.

All three share :mod:`drivers.fakes.far_end` (the heartbeat, the amplifier's thermal
flag and the log of what was applied) and :mod:`drivers.fakes.pacer` (1 kHz on absolute
deadlines); the two boards also share their tick loop, :mod:`drivers.fakes.board`.
"""
