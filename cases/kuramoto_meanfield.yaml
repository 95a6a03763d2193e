# Kuramoto mean-field limit (the dissertation's eq. 6.1 with m = 0), as a check of the
# spatially coupled model: a zeroth-order kernel (eq. 6.11) whose radius covers every
# oscillator, Shepard-normalised (eq. 6.6), reduces
#   theta' = Omega_i + K sum_j sin(theta_j - theta_i) W_ij / sum_j W_ij
# to theta' = Omega_i + (K/N) sum_j sin(theta_j - theta_i).
# N = 20 x 20, frequencies evenly spaced on [-gamma, gamma] (gamma = Omega_M = 1), IC 1.
#
# Checks (tests/physics/test_kuramoto.py): the order parameter jumps at K_c = 4 gamma/pi
# = 1.273 to R = pi/4 (Pazo 2005, a first-order transition for a uniform distribution).
simulation:
  case:
    workspace:
      constants:
        - n: 20
        - dx: 0.05
        - N: n^2
        - Delta: 2
        - kern: Wp01120
        - Omega_M: 1
        - K: 1.5
        - t_avg: 200 - 1000*0.1 + 0.05
      variables:
        - dt: 0.1
        - T: 0
        - R: 0
        - Rsum: 0
        - navg: 0
        - Rbar: 0
      particle_system:
        domain:
          cell_size: Delta|Delta
          minimum: 0|0
          maximum: 1|1
          boundary: cutoff|cutoff
        grid:
          gid: 0
          gpos: 0|0
          gsize: n*dx|n*dx
          gip_dist: dx|dx
      fields:
        - index: trunc(elem(r,1,0)/dx)*n + trunc(elem(r,0,0)/dx)
        - Omega: -Omega_M + 2*index*Omega_M/(N - 1)
        - theta: 2*pi*(index + 1)/N
        - wsum: sph_S(1, 1, 1, kern, Delta + 1e-6)
    integrate:
      scheme: rk4
      time: T
      rates:
        - theta: Omega + K*kuramoto(theta, Delta, kern)/wsum
    equations:
      - order: R = sqrt(fmean(cos(theta))^2 + fmean(sin(theta))^2)
      - accumulate: Rsum = Rsum + if(gt(T, t_avg), R, 0)
      - count: navg = navg + if(gt(T, t_avg), 1, 0)
      - average: Rbar = Rsum/max(navg, 1)
  parameter_space:
    simulated_time: 200
    print_interval: 20
