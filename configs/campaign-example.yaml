# Example campaign: three controllers (plus the stiffest passive seat) over ISO 7096
# classes, seeds, seated masses and a random actuator delay: 5 x 3 x 3 x 2 = 90
# scenarios x 4 controllers = 360 runs of 10 s; well under a minute on 2 cores.
#   seatctl campaign configs/campaign-example.yaml --out example-results
name: example
config: null                   # base config; null = the packaged paper.yaml
set:                           # every run
  excitation.duration_s: 10.0
controllers:
  - passive
  - name: passive
    label: passive-2A
    set: {controller.passive_current_a: 2.0}
  - skyhook
  - abcc
axes:
  excitation: [em1, em3, em5, em6, em8]
  seed: {range: [1, 4]}          # 1, 2, 3
  mass: [50, 80, 110]
  set:
    plant.delay_s: {uniform: [0.02, 0.06]}
samples: 2                     # draws of the random axes per grid point
sample_seed: 7
metrics: [fw_rms, vdv, mtvv, rms_rd, rd_pp, i_mean]
