# Damped harmonic oscillators on a 2-D grid, each with its own natural frequency.
#
#   x'' + 2 zeta w x' + w^2 x = 0,  x(0) = 1, x'(0) = 0,  w = w0 (1 + px + py)
#
# with px, py the particle position in the unit square, so 100 particles carry natural
# frequencies from about w0 to 3 w0. Exact (under-damped, wd = w sqrt(1 - zeta^2)):
#   x(t) = exp(-zeta w t) (cos(wd t) + zeta w / wd sin(wd t)).
#
# Checks: the predictor-corrector pair used as the explicit midpoint rule (predictor with
# dt/2, then corrector with the full dt) is second-order accurate: halving dt quarters the
# error (tests/engine/test_integrators.py). The field x_exact carries the analytic value so
# ParaView can show the error directly.
simulation:
  case:
    workspace:
      constants:
        - w0: 2*pi
        - zeta: 0.1
      variables:
        - dt: 0.005
        - T: 0
      particle_system:
        domain:
          cell_size: 0.5|0.5
          minimum: 0|0
          maximum: 2|2
          boundary: cutoff|cutoff
        grid:
          gid: 0
          gpos: 0|0
          gsize: 1|1
          gip_dist: 0.1|0.1
      fields:
        - w: w0*(1 + elem(r,0,0) + elem(r,1,0))
        - x: 1
        - v: 0
        - a: 0
        - x_exact: 1
    equations:
      - acc0: a = -w^2*x - 2*zeta*w*v
      - x_half: x = predictor(x, v, dt/2)
      - v_half: v = predictor(v, a, dt/2)
      - acc_half: a = -w^2*x - 2*zeta*w*v
      - x_full: x = corrector(x, v, dt)
      - v_full: v = corrector(v, a, dt)
      - clock: T = T + dt
      - exact: x_exact = exp(-zeta*w*T)*(cos(w*sqrt(1-zeta^2)*T) + zeta/sqrt(1-zeta^2)*sin(w*sqrt(1-zeta^2)*T))
  parameter_space:
    simulated_time: 2
    print_interval: 0.1
