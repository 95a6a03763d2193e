# The damped oscillators of cases/damped_oscillators.yaml, written as rate equations and
# advanced by the classic fourth-order Runge-Kutta scheme (an `integrate` block), plus a
# forced clock y' = cos(T), y(0) = 0 (exact y = sin T) that checks the stage times.
#
#   x' = v,  v' = -w^2 x - 2 zeta w v,   x(0) = 1, v(0) = 0,  w = w0 (1 + px + py)
#   exact x(t) = exp(-zeta w t) (cos(wd t) + zeta w / wd sin(wd t)), wd = w sqrt(1 - zeta^2)
#
# Checks (tests/engine/test_integrators.py): rk4 is fourth-order accurate (halving dt cuts
# the error 16-fold), rk2 and heun second, euler first, for x and for the forced y.
simulation:
  case:
    workspace:
      constants:
        - w0: 2*pi
        - zeta: 0.1
      variables:
        - dt: 0.01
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
        - y: 0
        - x_exact: 1
        - y_exact: 0
    integrate:
      scheme: rk4
      time: T
      rates:
        - x: v
        - v: -w^2*x - 2*zeta*w*v
        - y: cos(T)
    equations:
      - exact: x_exact = exp(-zeta*w*T)*(cos(w*sqrt(1-zeta^2)*T) + zeta/sqrt(1-zeta^2)*sin(w*sqrt(1-zeta^2)*T))
      - exact_y: y_exact = sin(T)
  parameter_space:
    simulated_time: 1
    print_interval: 0.1
