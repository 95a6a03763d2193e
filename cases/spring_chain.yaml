# A free-free chain of N = 8 equal masses m joined by 7 springs (strength K, rest length 1,
# no damping), started at rest in its lowest non-trivial normal mode and integrated with
# velocity Verlet (verlet_r / verlet_v) on the bonded force spring(v).
#
#   m u_n'' = K (u_{n+1} - u_n) - K (u_n - u_{n-1})   (the missing neighbour dropped at the ends)
#   u_n(0) = A cos(pi (n + 1/2)/N), A = 0.05, u_n'(0) = 0   (spring_chain_points.txt: x_n = n + u_n)
#   u_n(t) = u_n(0) cos(w1 t),  w1 = 2 sqrt(K/m) sin(pi/(2N)) = 0.3902 (K = m = 1)
#
# The bonds (spring_chain_bonds.txt) join particle k to k+1; initial_length is given as 1
# (the default would be the displaced starting length). In 1-D the springs stay linear while
# the particles keep their order, so the only error is Verlet's: its discrete solution is
# u_n(0) cos(k theta), cos(theta) = 1 - (w1 dt)^2/2, a phase lead of w1 t (w1 dt)^2/24.
#
# Checks (tests/physics/test_springs.py): after one period T = 2 pi/w1 the displacements and
# velocities return to the start, after T/2 they are the negated mode, to within Verlet's
# phase error (second order in dt); float32 agrees with float64. The default dt is T/64.
simulation:
  case:
    workspace:
      constants:
        - N: 8
        - K: 1
        - m: 1
        - w1: 2*sqrt(K/m)*sin(pi/(2*N))
        - T1: 2*pi/w1
      variables:
        - dt: T1/64
        - T: 0
      particle_system:
        domain:
          cell_size: 1
          minimum: -2
          maximum: 10
          boundary: cutoff
        grid:
          gid: 0
          file: spring_chain_points.txt
        springs:
          connectivity: spring_chain_bonds.txt
          initial_length: 1
          strength: K
          damping: 0
      fields:
        - v: 0
        - a: spring(v)/m
        - u: r - id
    equations:
      - move: r = verlet_r(r, v, a, dt)
      - force: a = spring(v)/m
      - kick: v = verlet_v(v, a, dt)
      - clock: T = T + dt
      - displacement: u = r - id
  parameter_space:
    simulated_time: T1
    print_interval: T1/2
