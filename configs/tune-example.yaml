# Example tune: ABC-C gains against mean FW-RMS over ISO 7096 EM1-EM9 at 50/80/110 kg,
# judged on held-out seeds and masses beside the defaults and the best constant current.
# 27 training scenarios of 20 s; the budget below takes a few minutes on 2 cores.
#   seatctl tune configs/tune-example.yaml --out tune-results
name: abcc-tune
config: null                   # base config; null = the packaged paper.yaml
controller: abcc
set:
  excitation.duration_s: 20.0   # long enough that gains fitted to one seed generalise
gains:                         # searched; log: search the logarithm (scale-free gains)
  controller.k1: {low: 1.0, high: 200.0, log: true}
  controller.k2: {low: 1.0, high: 200.0, log: true}
  controller.r: {low: 1.0e-5, high: 0.1, log: true}
  controller.eps10_hz: {low: 0.2, high: 4.0}
  controller.eps20_hz: {low: 0.5, high: 8.0}
  controller.tau_c_s: {low: 0.0, high: 0.2}
  controller.release_rate_a_s: {low: 2.0, high: 200.0, log: true}   # 0 would switch it off
objective:                     # metric: weight
  fw_rms: 1.0
normalise: false               # true: each scenario relative to the default gains
train:
  axes:
    excitation: [em1, em2, em3, em4, em5, em6, em7, em8, em9]
    mass: [50, 80, 110]
    seed: [1]
heldout:                       # other seeds and masses
  axes:
    excitation: [em1, em2, em3, em4, em5, em6, em7, em8, em9]
    mass: [65, 95]
    seed: [101, 102]
passive_currents_a: {linspace: [0.0, 2.0, 9]}   # 0, 0.25, ... 2 A
search:
  popsize: 4                   # x 7 gains = 28 candidates per generation
  maxiter: 5
  seed: 1
  tol: 0.0
  polish: false
