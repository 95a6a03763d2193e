# Exponential decay, one rate per particle: dy/dt = -k y, y(0) = 1, exact y(t) = exp(-k t).
#
# Checks: the explicit Euler integrator (euler) is first-order accurate. 64 particles on a
# 1-D line carry rates k = k0*(1 + x), x the particle position in [0, 1); halving dt halves
# the error at t = 1 (tests/engine/test_integrators.py fits the order from dt = 0.02...0.0025).
# No interaction operator is used, so the plan builds no neighbour list.
simulation:
  case:
    workspace:
      constants:
        - k0: 2
      variables:
        - dt: 0.01
        - T: 0
      particle_system:
        domain:
          cell_size: 0.25
          minimum: 0
          maximum: 4
          boundary: cutoff
        grid:
          gid: 0
          gpos: 0
          gsize: 1
          gip_dist: 1/64
      fields:
        - k: k0*(1 + r)
        - y: 1
        - y_exact: 1
          print: true
    equations:
      - clock: T = T + dt
      - decay: y = euler(y, -k*y, dt)
      - exact: y_exact = exp(-k*T)
  parameter_space:
    simulated_time: 1
    print_interval: 0.1
  output:
    data: fmax(abs(y - y_exact))
    time: T
    file: max_error.txt
    condition: write_case
