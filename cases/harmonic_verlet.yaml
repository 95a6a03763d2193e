# Undamped harmonic oscillators integrated with velocity Verlet (verlet_r / verlet_v).
#
#   x'' = -w^2 x,  x(0) = 1, v(0) = 0,  w = w0 (1 + id/N)  (16 particles)
#
# Checks: velocity Verlet is second-order accurate in x, and its energy error on a harmonic
# oscillator stays bounded with no secular drift: the largest relative error of
# E = (v^2 + w^2 x^2)/2 over a run is (w dt)^2/4 (tests/engine/test_integrators.py).
simulation:
  case:
    workspace:
      constants:
        - w0: 1
      variables:
        - dt: 0.05
        - T: 0
      particle_system:
        domain:
          cell_size: 1
          minimum: 0
          maximum: 16
          boundary: cutoff
        grid:
          gid: 0
          gpos: 0
          gsize: 16
          gip_dist: 1
      fields:
        - w: w0*(1 + id/16)
        - x: 1
        - v: 0
        - a: -w^2
        - energy: w^2/2
    equations:
      - move: x = verlet_r(x, v, a, dt)
      - force: a = -w^2*x
      - kick: v = verlet_v(v, a, dt)
      - clock: T = T + dt
      - energy: energy = (v^2 + w^2*x^2)/2
  parameter_space:
    simulated_time: 20
    print_interval: 1
