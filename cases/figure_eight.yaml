# The Chenciner-Montgomery figure-eight: three equal masses chasing each other on one
# figure-eight curve (Chenciner & Montgomery 2000; initial values of C. Moore 1993 / Simó).
#
#   G = 1, m = 1; x_0 = -x_1 = (0.97000436, -0.24308753), x_2 = 0 (figure_eight_points.txt);
#   v_2 = -2 v_0 = -2 v_1 = (-0.93240737, -0.86473146); period T = 6.32591398.
#
# nbody(m, G) over all pairs, velocity Verlet. Checks: after one period every body is back
# at its start; the total momentum stays zero, so the centre of mass stays at the origin,
# at every frame (tests/physics/test_nbody.py).
simulation:
  case:
    workspace:
      constants:
        - G: 1
        - m: 1
        - vx: -0.93240737
        - vy: -0.86473146
        - period: 6.32591398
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
          file: figure_eight_points.txt
      fields:
        # bodies 0 and 1 move at -v_2/2, body 2 at v_2
        - v: (3*eq(id, 2) - 1)*vx/2|(3*eq(id, 2) - 1)*vy/2
        - a: nbody(m, G)/m
    equations:
      - move: r = verlet_r(r, v, a, dt)
      - force: a = nbody(m, G)/m
      - kick: v = verlet_v(v, a, dt)
      - clock: T = T + dt
  parameter_space:
    simulated_time: period
    print_interval: period/8
