# seatctl on a Speedgoat target over UDP (docs/design.md 10, `udp`).
# Keys not set here take the defaults of configs/paper.yaml's schema (the paper's seat,
# ABC-C, watchdog limits). Every key can be overridden: --set backend.udp.peer=10.0.0.2:25000
#
# Commission first against the fake target on this PC:
#   seatctl fake-target --config configs/rig-udp.yaml --status-file fake.jsonl &
#   seatctl run --config configs/rig-udp.yaml

backend:
  name: udp
  udp:
    bind: 127.0.0.1:25001      # host:port this daemon listens on (sensor packets arrive here)
    peer: 127.0.0.1:25000      # host:port of the target; datagrams from anyone else are refused
    auth_key_file: ""          # optional HMAC key file (same file on the target): every packet
                               # then carries a tag and untagged ones are refused. Make it with
                               #   head -c 32 /dev/urandom > link.key && chmod 600 link.key
                               # Only the path goes here, never the key itself.
  amplifier:                   # OPA549 stage behind the target's analog out
    transconductance_a_v: 0.5  # A per input volt (sense resistor and gain of the stage), <= 2
    offset_v: 0.0              # input volts at 0 A (measure it with the coil connected)
    v_min: -10.0               # lowest volts the analog out puts out
    v_max: 10.0                # highest volts it puts out; offset_v must lie in v_min..v_max and
                               # offset_v + watchdog.i_max_a / transconductance_a_v <= v_max
    status_timeout_s: 0.010    # far-end status (every 1 ms) older than this, or E/S high not
                               # confirmed within it, trips the watchdog on `amplifier`

runtime:
  pacing: input                # the target's sensor packets pace the loop
  input_timeout_s: 0.005       # wait for a late sample; a read never waits past stale_age_s

watchdog:
  i_max_a: 2.0
  stale_age_s: 0.005           # 0 A when the newest sample is 5 ms old (host clock): a
                               # frame a fraction of a period late is not a missing one
