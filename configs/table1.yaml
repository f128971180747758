# The six scenarios of the paper's Table 1 (Belov et al.): a base scenario and one
# change per row. Units: kg, s, m. T is the period of h(t) = h0 + A*sin(2*pi*t/T).
name: table1
base:
  m: 4.1          # upper-body mass, kg
  T: 1.88         # period, s
  A: 0.05         # amplitude, m
  h0: 0.2         # mean base height, m
  duration: 10.0  # logged time, s (100 Hz)
  warmup_min: 5.0 # s, rounded up to whole periods
  timestep: 0.001 # s
  integrator: implicitfast
variants:
  - {label: baseline}
  - {label: amp, A: 0.08}
  - {label: high, h0: 0.15}
  - {label: mass, m: 8.1}
  - {label: freq_high, T: 0.94}
  - {label: freq_low, T: 3.77}
refine: true
