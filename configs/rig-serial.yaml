# seatctl with the USB-serial DAC board (docs/design.md 10, `serial`; frames in
# drivers/serial_protocol.py). 921 600 Bd 8N1: the 24-byte sensor frame at 1 kHz loads the
# board->host direction to 26 %, the 12-byte setpoint the other to 13 %.
# Keys not set here take the schema defaults (the paper's seat, ABC-C, watchdog limits).
# On FTDI adapters set the latency timer to 1 ms first:
#   echo 1 > /sys/bus/usb-serial/devices/ttyUSB0/latency_timer

backend:
  name: serial
  serial:
    port: /dev/ttyUSB0         # a udev symlink (/dev/seat-dac) is steadier across replugs
    baudrate: 921600
  amplifier:                   # OPA549 stage behind the board's DAC (dac_mv)
    transconductance_a_v: 0.5  # A per input volt (sense resistor and gain of the stage), <= 2
    offset_v: 0.0              # input volts at 0 A (measure it with the coil connected)
    v_min: -10.0               # lowest volts the board's DAC puts out
    v_max: 10.0                # highest volts it puts out; offset_v must lie in v_min..v_max and
                               # offset_v + watchdog.i_max_a / transconductance_a_v <= v_max
    status_timeout_s: 0.010    # far-end status (every 1 ms) older than this, or E/S high not
                               # confirmed within it, trips the watchdog on `amplifier`

runtime:
  pacing: input                # the board's sensor frames pace the loop
  input_timeout_s: 0.005       # wait for a late sample; a read never waits past stale_age_s

watchdog:
  i_max_a: 2.0
  stale_age_s: 0.005           # 0 A when the newest sample is 5 ms old (host clock): a
                               # frame a fraction of a period late is not a missing one
