# One-dimensional wet-bed dam break with SWE-SPH (dissertation section 5.1, figures 5.1-5.2;
# ../shared/reference/validation.md section 3, the Stoker solution). The dissertation's text
# does not print figure 5.1's depths; these are validation.md's check values: h_L = 10 m for
# x < x0 = 0, h_R = 5 m for x > x0, u = 0, g = 9.81, to the figure's final time t = 0.1 s.
# Exact: middle state h_m = 7.269204 m, u_m = 2.919933 m/s, shock speed S = 9.353758 m/s.
#
# Method (every term an SFL equation):
#   * particles of equal volume per unit width m = h dx (the "mass"): spacing dxL = Lh/nx on
#     the left, dxR = dxL h_L/h_R on the right (nx*h_R/h_L must be a whole number);
#   * depth from the kernel sum with the bed correction, eq. 2.43/5.1,
#     b_i = sum_j m_j W_ij + sum_j (m_j/b_j)(z_j - z_i) W_ij = sph_S(1,m,1) + sph_X(z,m,b),
#     and the smoothing length following the depth, eq. 2.47 in 1-D, H_i = eta m_i/b_i
#     (H_i = H0 b0/b_i); both solved together by the fixed-point iteration of eq. 2.45-2.46
#     in an iterate block (from the previous step's depth, until max|b^k - b^(k-1)| <=
#     tol max b). Kernel radius 2H_i, pairs use (H_i + H_j) (h_ij averaging of the engine);
#   * momentum, eq. 5.2: dv/dt = -g sum_j m_j grad W_ij - g sum_j (m_j/b_j)(z_j - z_i) grad W_ij
#     - n^2 g |v| v / b^(4/3) + D_i = -g sph_G(1,m,1) - g sph_G00(z,m,b) - friction + D;
#   * artificial diffusion, eq. 5.3, D_i = alpha c h sum_j (m_j/b_j)(v_j - v_i) r_ji/r_ji^2
#     grad W_ij with c = sqrt(g b), h = H, on compressive pairs, with the MUSCL slope limiter
#     (the slope dv = sph_G00(v,m,b); each side's reconstruction minmod-limited): sph_A2. Two
#     changes make it conserve momentum exactly: the pair coefficient is the mean of alpha c H
#     over the pair (two calls) and the volume weight m_j/sqrt(b_i b_j) instead of m_j/b_j,
#     and sph_A2 limits each side by its own slope (the original's sph_A1 uses particle i's
#     slope for both sides and loses 0.14 % of the momentum by t = 0.1 s at nx = 200, 0.50 %
#     with alpha = 0.1). alpha = 1, not the printed 0.1: with 0.1 the middle state rings
#     (L1 errors 3-4x larger at nx = 200, with sph_A1 or sph_A2);
#   * cubic spline kernel (M4) with eta = 2: on a uniform lattice with H a whole multiple of
#     dx its kernel sum is exactly 1, so the undisturbed depths are exactly h_L and h_R (the
#     Wendland C2 kernel's sum is 1.002 at eta = 2, 1.006 at 1.5: a 0.6 % depth error);
#   * symmetric (mirror) walls at x0 -+ Lh, v odd across them; the waves stay inside
#     [x0 - 1.0, x0 + 0.94] by t = 0.1, Lh = 1.5 keeps them 0.5 m off the walls;
#   * semi-implicit Euler (drift, depth, kick) with the fixed dt = cfl H_L/(2 sqrt(g h_max))
#     (2 sqrt(g h_L) bounds |u| + c; one lax.scan per frame, differentiable).
# Bathymetry: the field z (a Gaussian bump of height zb at xb, width wb; zb = 0 here) enters
# eq. 5.1 and 5.2 as above. With --set hR=10 the scene is a lake at rest, with zb > 0 over a
# bump (volumes m = (h - z) dx on the uniform lattice), which stays at rest to round-off
# (max |u| 2e-13 m/s over 1 s; equal volumes over the bump, irregularly spaced, slosh at
# ~5e-3 m/s).
#
# Checks (tests/physics/test_swe_dam_break.py, benchmarks/validation/swe_dam_break.py,
# docs/validation/swe_dam_break.*): L1 of h and u against the exact solution (mean absolute
# error over [x0 - Lh, x0 + Lh]) and the shock position (where h crosses (h_m + h_R)/2)
# against x0 + S t. Measured (float64, t = 0.1 s; first order, as expected with a shock):
#     nx  particles  L1(h) [m]  L1(u) [m/s]  shock error [m]
#     50         75     0.0788       0.0997          -0.0031
#    100        150     0.0401       0.0468          +0.0020
#    200        300     0.0205       0.0246          +0.0012 (0.08 spacings)
#    400        600     0.0102       0.0118          +0.0006
#    800       1200     0.0051       0.0063          +0.0003
# Momentum sum m v = t g (h_L^2 - h_R^2)/2 (the wall forces) to round-off; the depth iteration
# takes 10-14 passes in the steps sampled; the kernel depths' volume stays within 2.5e-4 of
# sum m at nx = 100.
# Outputs (every frame): diagnostics.txt = time, then the 2x2 matrix [momentum sum m v,
# max |v| | passes of the last depth iteration, largest kernel radius 2H over the cell size
# (must stay <= 1)].
simulation:
  case:
    workspace:
      constants:
        - g: 9.81
        - hL: 10            # upstream depth [m]
        - hR: 5             # downstream depth [m]
        - x0: 0             # dam position [m]
        - Lh: 1.5           # length on each side of the dam [m]
        - nx: 200           # particles over the upstream length Lh
        - dxL: Lh/nx
        - dxR: dxL*hL/hR
        - K: Wp32210        # cubic spline (M4), 1-D
        - eta: 2            # smoothing length over particle spacing, H = eta m/b
        - csize: Lh/floor(Lh/(2.5*eta*max(dxL, dxR)))
        - alpha: 1          # artificial diffusion coefficient (eq. 5.3)
        - nman: 0           # Manning coefficient (eq. 5.2)
        - zb: 0             # bed bump height [m]
        - xb: x0            # bed bump position [m]
        - wb: 0.3           # bed bump width [m]
        - cfl: 0.4
        - tol: 1e-8         # depth iteration: relative change of the last pass
      variables:
        - dt: cfl*eta*dxL/(2*sqrt(g*max(hL, hR)))
        - T: 0
        - nit: 0
      particle_system:
        domain:
          cell_size: csize
          minimum: (x0 - Lh)/csize
          maximum: (x0 + Lh)/csize
          boundary: symmetric
        grid:
          gid: 0
          gpos: x0 - Lh
          gsize: Lh
          gip_dist: dxL
        grid:
          gid: 1
          gpos: x0
          gsize: Lh
          gip_dist: dxR
      fields:
        - z: zb*exp(-((r - xb)/wb)^2)
        - b: if(lt(r, x0), hL, hR) - z
        - m: b*if(lt(r, x0), dxL, dxR)
        - b_prev: 0
          print: false
        - H: eta*m/b
        - v: 0
          symmetric: false
        - dv: 0
          print: false
        - nu: 0
          print: false
        - sb: 1
          print: false
        - a: 0
    equations:
      - drift: r = euler(r, v, dt)
      - reset: nit = 0
      - iterate:
          name: depth
          max_iterations: 60
          until: lte(fmax(abs(b - b_prev)), tol*fmax(b))
          equations:
            - keep: b_prev = b
            - radius: H = eta*m/b
            - kernel_sum: b = sph_S(1, m, 1, K, 2*H) + sph_X(z, m, b, K, 2*H)
            - count: nit = nit + 1
      - slope: dv = sph_G00(v, m, b, K, 2*H)
      - coefficient: nu = alpha*sqrt(g*b)*H
      - root: sb = sqrt(b)
      - acceleration: a = -g*(sph_G(1, m, 1, K, 2*H) + sph_G00(z, m, b, K, 2*H)) - nman^2*g*abs(v)*v/b^(4/3) + (nu*sph_A2(dv, v, m, sb, K, 2*H) + sph_A2(dv, v, m*nu, sb, K, 2*H))/(2*sb)
      - kick: v = euler(v, a, dt)
      - clock: T = T + dt
  parameter_space:
    simulated_time: 0.1
    print_interval: 0.01
  output:
    file: diagnostics.txt
    time: T
    data: fsum(m*v);fmax(abs(v))|nit;fmax(2*H)/csize
    condition: write_case
