# A 2-D Lennard-Jones fluid: md(eps, sigma, rcut, shift) over the cell-list neighbours,
# velocity Verlet with a fixed step, in a periodic box (reduced units eps = sigma = m = 1).
#
#   480 particles start on a triangular lattice (nx = 20 by ny = 24 rows: two offset grid
#   blocks) of spacing lat, at number density rho = 0.7, with normal random velocities of
#   variance T0 = 1 per component minus their mean (zero total momentum). The lattice melts
#   within t ~ 1 and the kinetic temperature settles near T = 0.8. The potential is cut at
#   rcut = 2.5 sigma and energy-shifted (shift 1: V(d) - V(rcut), continuous at the cutoff;
#   the force is the plain LJ force and jumps there by f(rcut) = 0.039); dt = 0.005.
#
# Outputs: the total energy E = sum m v^2/2 + fsum(md_energy(...)) and the total momentum
# P = sum m v (variables E and P every step; energy.txt and momentum.txt once per frame).
#
# Checks (tests/physics/test_lennard_jones.py, float64, t = 10, E sampled every 0.05):
# E = -502.3 fluctuates with std 3.02e-2 at dt = 0.005 and 8.52e-3 at dt/2 (ratio 0.282:
# dt^2, statistically, since the chaotic trajectories differ); no drift beyond the random
# walk the cutoff's force jump adds (least-squares drift from t = 1 on: 1.2e-2 and -8.9e-3,
# below 2.4e-5 of E); the momentum stays zero to round-off (largest |P| 9.8e-14).
# --set shift=2 (force-shifted: force and energy continuous) gives ratio 0.231 and a drift
# of 0.19 std at dt/2; --set rho="2/(sqrt(3)*2^(1/3))" --set T0=0.1 a cold crystal at the
# pair minimum (no pair crosses the cutoff): ratio 0.249, drift 0.07 std; T0=0 on top
# leaves every particle at rest with |F| < 1e-12.
simulation:
  case:
    workspace:
      constants:
        - m: 1
        - epsilon: 1
        - sigma: 1
        - rc: 2.5
        - shift: 1                                  # md's truncation: 1 energy-shifted
        - rho: 0.7
        - T0: 1
        - nx: 20
        - ny: 24                                    # even: the box is periodic in y
        - lat: sqrt(2/(sqrt(3)*rho))                # triangular lattice of density rho
        - hy: lat*sqrt(3)/2                         # row spacing
        - Lx: nx*lat
        - Ly: ny*hy
        - mx: floor(Lx/rc)                          # cells per axis, each at least rc
        - my: floor(Ly/rc)
      variables:
        - dt: 0.005
        - T: 0
        - E: 0
        - P: 0|0
      particle_system:
        domain:
          cell_size: Lx/mx|Ly/my
          minimum: 0|0
          maximum: mx|my
          boundary: periodic|periodic
        # rows at y = (2k+1) hy, x = (i+1/2) lat, and rows at y = 2k hy, x = i lat
        grid:
          gid: 0
          gpos: 0|0
          gsize: Lx|Ly
          gip_dist: lat|2*hy
        grid:
          gid: 0
          gpos: -lat/2|-hy
          gsize: Lx|Ly
          gip_dist: lat|2*hy
      fields:
        - v0: nrand(0, sqrt(T0))|nrand(0, sqrt(T0))
          print: false
        - v: v0 - fmean(v0)
        - a: md(epsilon, sigma, rc, shift)/m
        - epot: md_energy(epsilon, sigma, rc, shift)
    equations:
      - move: r = verlet_r(r, v, a, dt)
      - force: a = md(epsilon, sigma, rc, shift)/m
      - kick: v = verlet_v(v, a, dt)
      - energy: epot = md_energy(epsilon, sigma, rc, shift)
      - total: E = fsum(m*transpose(v)*v)/2 + fsum(epot)
      - momentum: P = fsum(m*v)
      - clock: T = T + dt
  parameter_space:
    simulated_time: 10
    print_interval: 0.5
    seed: 1
  output:
    file: energy.txt
    data: E
    condition: write_case
  output:
    file: momentum.txt
    data: P
    condition: write_case
