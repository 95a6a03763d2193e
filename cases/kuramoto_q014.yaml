# Spatially coupled phase oscillators with inertia at a small relative kernel radius (the
# dissertation's chapter 6, eq. 6.5-6.12, figure 6.1E-F).
#
#   m theta'' + theta' = Omega_i + K sum_j sin(theta_j - theta_i) W_ij / sum_j W_ij
#
# The model of kuramoto_q046.yaml with a small kernel: N = 20 x 20 oscillators on a square
# grid of spacing dx = 0.05, natural frequencies evenly spaced on [-Omega_M, Omega_M] by the
# dissertation's index i = (k-1) n + j (eq. 6.8), first-order kernel W = 1 - d/Delta
# (eq. 6.12) with Delta = 0.19 (q = Delta/d_max = 0.19/(sqrt(2)*0.95) ~ 0.14), Shepard-
# normalised (eq. 6.6), Omega_M = 5, m = 0.85, classic RK4 with dt = 0.1 to t = 500.
# ic = 1: theta = 2 pi i/N, theta' = Omega_i (eq. 6.9); ic = 2: theta = theta' = 0 (eq. 6.10).
# Outputs: the order parameter R = |mean exp(i theta)| per frame (order.txt) and its average
# Rbar over the last 2000 steps (a variable).
#
# Checks (notebooks/kuramoto_hysteresis.py): below the critical q the local and the global
# behaviour separate and there is no hysteresis: neither IC reaches a globally locked state
# for K <= 24, IC 1 and IC 2 give the same Rbar-K curve (their difference averaged over
# +-2 in K stays below 0.1; single K values differ by up to ~0.15, with either sign, as the
# partially locked states are multistable) and synchronisation starts early (K_C1 ~ 2.5).
# The domain is 6 cells of Delta (1.14) to cover the grid.
# Sweep K with: nauticle sweep cases/kuramoto_q014.yaml --param K=0:24:25 --param ic=1,2
simulation:
  case:
    workspace:
      constants:
        - n: 20
        - dx: 0.05
        - N: n^2
        - Delta: 0.19
        - kern: Wp11120
        - Omega_M: 5
        - m: 0.85
        - K: 8
        - ic: 1
        - t_avg: 500 - 2000*0.1 + 0.05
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
          maximum: 6|6
          boundary: cutoff|cutoff
        grid:
          gid: 0
          gpos: 0|0
          gsize: n*dx|n*dx
          gip_dist: dx|dx
      fields:
        - index: trunc(elem(r,1,0)/dx)*n + trunc(elem(r,0,0)/dx)
        - Omega: -Omega_M + 2*index*Omega_M/(N - 1)
        - theta: if(eq(ic, 1), 2*pi*(index + 1)/N, 0)
        - omega: if(eq(ic, 1), Omega, 0)
        - wsum: sph_S(1, 1, 1, kern, Delta + 1e-6)
    integrate:
      scheme: rk4
      time: T
      rates:
        - theta: omega
        - omega: (Omega - omega + K*kuramoto(theta, Delta, kern)/wsum)/m
    equations:
      - order: R = sqrt(fmean(cos(theta))^2 + fmean(sin(theta))^2)
      - accumulate: Rsum = Rsum + if(gt(T, t_avg), R, 0)
      - count: navg = navg + if(gt(T, t_avg), 1, 0)
      - average: Rbar = Rsum/max(navg, 1)
  parameter_space:
    simulated_time: 500
    print_interval: 10
  output:
    data: R
    time: T
    file: order.txt
    condition: write_case
