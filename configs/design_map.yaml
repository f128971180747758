# A small design-space map: 3 masses x 3 periods x 2 amplitudes around Table 1's
# baseline. The heat maps (fig_map_k.png, fig_map_alpha0.png, fig_map_ratio.png) are
# drawn over T (x) and m (y), one panel per amplitude. The spring grid simulates each of
# its 7 x 5 springs for every scenario and draws fig_landscape_<label>.png, the energy
# over (k, alpha0) with the closed-form and refined springs marked. Units: kg, s, m,
# N*m/rad, rad.
name: design_map
base: {m: 4.1, T: 1.88, A: 0.05, h0: 0.2}
grid:
  m: [4.1, 8.1, 12.1]
  T: [0.94, 1.88, 3.77]
  A: [0.05, 0.08]
plots:
  map: [T, m]
springs:
  k: [0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0]
  alpha0: [-2.6, -2.5, -2.4, -2.3, -2.2]
refine: true
