# seatctl with the amplifier board on CAN (docs/design.md 10, `can`).
# Messages: drivers/seatctl.dbc (setpoint 0x100 host->board, status 0x101 and sensors 0x102
# board->host, all every 1 ms: about 41 % of a 1 Mbit/s bus).
# Keys not set here take the schema defaults (the paper's seat, ABC-C, watchdog limits).
#
# Commission first without the board: the fake board runs the simulated seat on a
# python-can virtual channel (see the drivers README section), or serve it to this
# process over socketcand:  --set backend.can.interface=socketcand --set backend.can.port=29536

backend:
  name: can
  can:
    interface: socketcan       # python-can interface: socketcan on the rig, virtual in tests
    channel: can0              # `ip link set can0 up type can bitrate 1000000` first
    bitrate: 1000000           # 1 Mbit/s: the three 1 kHz frames need ~405 kbit/s
    dbc: ""                    # empty = the packaged drivers/seatctl.dbc
    send_timeout_s: 0.001      # a setpoint that cannot leave within a tick faults the link
  amplifier:                   # OPA549 stage behind the board's DAC (AmpVolts)
    transconductance_a_v: 0.5  # A per input volt (sense resistor and gain of the stage), <= 2
    offset_v: 0.0              # input volts at 0 A (measure it with the coil connected)
    v_min: -10.0               # lowest volts the board's DAC puts out  (within the DBC's AmpVolts, +/- 10 V)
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
