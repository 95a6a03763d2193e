# Two-body Kepler orbit: nbody(m, G) over all pairs, integrated with velocity Verlet.
#
#   two bodies of mass m = 1/2 (total M = 1, G = 1) at (-1/2, 0) and (1/2, 0), moving at
#   -+u along y, u = sqrt(1/2)/2: separation 1 at apoapsis and relative speed sqrt(1/2),
#   so the relative orbit has a = 2/3, e = 1/2 and the period T = 2 pi a^(3/2) = 3.42050...
#
# Checks: after one analytic period the bodies are back where they started, with an error
# that falls as dt^2; the total energy E = sum m v^2/2 - G m m/d and the angular momentum
# sum m (x v_y - y v_x) are conserved; d/dG of the final position matches a finite
# difference (tests/physics/test_nbody.py).
simulation:
  case:
    workspace:
      constants:
        - G: 1
        - m: 0.5
        - u: sqrt(0.5)/2
      variables:
        - dt: 0.001
        - T: 0
      particle_system:
        domain:
          cell_size: 1|1
          minimum: -4|-4
          maximum: 4|4
          boundary: cutoff|cutoff
        grid:
          gid: 0
          gpos: -1|-0.5
          gsize: 2|1
          gip_dist: 1|1
      fields:
        - v: 0|(2*id-1)*u
        - a: nbody(m, G)/m
    equations:
      - move: r = verlet_r(r, v, a, dt)
      - force: a = nbody(m, G)/m
      - kick: v = verlet_v(v, a, dt)
      - clock: T = T + dt
  parameter_space:
    simulated_time: 3.4205
    print_interval: 0.5
