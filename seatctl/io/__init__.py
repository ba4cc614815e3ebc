"""How seatctl reads and writes files: the daemon recording's format, its channels, its
reader (the one :class:`~seatctl.io.recording.Recording`), the loaders that turn a CSV or
HDF5 file into the seat's signals (keyed by file suffix), and the guards that refuse a
path which would hang, crash or write nowhere.

The bottom layer: it imports nothing of seatctl but its errors, so every layer, the config
engine included, can read files through it.
"""
