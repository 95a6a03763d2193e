# Wind-driven currents in a square shallow lake with SWE-SPH (dissertation section 5.2-5.3,
# eq. 5.4-5.9, table 5.1, figures 5.3-5.4; ../shared/reference/validation.md section 5).
# The same scene, with --set, is the narrow closed channel of the set-up check and the lake
# at rest of the well-balance check (benchmarks/validation/lakes.py, tests/physics/test_lakes.py).
#
# Lake: Lx x Ly = 2 km x 2 km (the dissertation does not print the size), surface at z = 0
# at rest. Bathymetry (table 5.1 parameters ab = alpha, bb = beta):
#     z(x, y) = -2 - ab |bb x/Lx - (bb - 1)|
#   1a (ab = 0):          flat bed, depth 2 m;
#   1b (ab = 1, bb = 1):  linear, depth 2 m at x = 0 to 3 m at x = Lx;
#   1c (ab = 1, bb = 2):  V-shaped, 3 m at both shores, 2 m on the centre line x = Lx/2.
# These are the cross-sections of figure 5.3 and the text ("the linear 1b and bi-linear 1c
# bed shapes"); eq. 5.9 as printed, z = -2 - (alpha/beta)|x - beta 10^-3|, is garbled in the
# available text (read literally it gives depths of ~2 m +- 1 mm, or with x in km a V for
# beta = 1 and a ramp for beta = 2, the opposite of the text), so the figure is followed.
#
# Method (every term an SFL equation; the dam break's, cases/swe_dam_break.yaml, in 2-D):
#   * particles of constant water volume m (m^3) on a cell-centred lattice of spacing dx,
#     m = (0 - z) dx^2/S0, where S0 = 1.0012082303 is the kernel's sum over the square lattice,
#     dx^2 sum_j W(r_j, H), at its own smoothing length H = eta dx/sqrt(S0) (a fixed point;
#     computed and checked by tests/physics/test_lakes.py): then b = -z is the exact
#     fixed point of the depth iteration and the lattice is the discrete lake at rest (the
#     pressure sums cancel by the lattice's symmetry; mirror walls continue the lattice). The
#     dissertation used equal volumes and let the surface relax; this starts at rest;
#   * the bed elevation z follows the particles: the bathymetry expression of the position is
#     re-evaluated after every drift (a field's initial value is not re-evaluated: without
#     this equation each particle keeps the bed of its starting point, and the gyres stall
#     at ~0.01 m/s);
#   * depth from the kernel sum with the bed correction, eq. 5.4/2.43,
#     b_i = sph_S(1,m,1) + sph_X(z,m,b), and the smoothing length following the depth,
#     eq. 2.47 in 2-D, H_i = eta sqrt(m_i/b_i), solved together by the fixed-point iteration
#     (eq. 2.45-2.46) of an iterate block, as in the dam break;
#   * momentum, eq. 5.5: -g sph_G(1,m,1) - g sph_G00(z,m,b) - n^2 g |v| v/b^(4/3) + S_w + D;
#   * wind shear, eq. 5.6-5.7: S_w = k_v |w| w / b with the wind w at 10 m, |w| = 14.14 m/s,
#     k_v = 1.2e-6 + 2.25e-6 (1 - 5.6/|w|)^2 = 2.02e-6 (tau/rho = k_v |w|^2 = 4.04e-4 m^2/s^2).
#     The direction is along y (wx = 0, wy = 14.14), parallel to the bed contours of 1b/1c
#     (the text gives only |w|; the figure's arrow is not in the text). The wind is ramped
#     up linearly over tramp = 1 h (S_w min(T/tramp, 1)): it starts fewer seiches, which
#     decay only slowly (the steady state is the same);
#   * artificial diffusion, eq. 5.8, alpha = 0.1 (the printed value), without the slope
#     limiter ("the slope-limiter has been omitted" for the lakes): sph_A, in the dam break's
#     momentum-conserving symmetric form (mean of alpha c H over the pair, m_j/sqrt(b_i b_j));
#   * Manning n = 0.02; g = 9.81;
#   * Wendland C2 kernel (Wp52220) with eta = 3 (support 6 dx, ~110 neighbours). With the
#     cubic spline the lattice is unstable at ~50 neighbours (pairing: a lake at rest
#     without wind reached 0.16 m/s within 2000 s); with Wendland C2 it is stable. eta = 3,
#     not 2, because at eta = 2 the gyres are 4-5 times too slow, a discretisation error
#     (issue 13; 1b at dx = 100 m, 25 h, the last 2 h; benchmarks/validation/lake_budget.py):
#     the pressure term's pair forces are central, so where the particle arrangement is
#     anisotropic they carry a shear stress (the "crystallic" layout of the dissertation's
#     section 5.3), and it is large next to the wind's: the wind's torque on the water is
#     tau curl(1/b), a surface slope of ~4e-6, while the plain kernel gradient of the depth
#     has a zeroth-order error of ~(S0 - 1) b/dx = 3e-5 at eta = 2 (S0 - 1 = 1.2e-3; 1.6e-4
#     at eta = 3). Measured: at eta = 2 the circulation of the time-mean pressure term around
#     a 1.7 km loop is +0.084 m^2/s^2 against the wind's -0.095 (friction +0.004, diffusion
#     +0.006), the lattice acts as a solid for the first ~7 h (rms particle displacement 35 m
#     at 2 h, 26 m at 3 h; kinetic energy 2e-5 m^2/s^2 where the finite-difference solution
#     has 1.4e-3), and the largest mean speed is 0.029 m/s; the artificial diffusion takes
#     95 % of the wind's work, nearly all of it from the particle-scale fluctuations. At
#     eta = 3 the pressure term's share of the torque falls to 22 % and 1b reaches 0.11 m/s,
#     against 0.12-0.15 m/s of an independent finite-difference solver of the same
#     equations (benchmarks/validation/lake_fd.py, grid-converged; 0.123 with the diffusion's
#     shear viscosity alpha c H/16 = 9 m^2/s, 0.148 nearly inviscid). The dissertation
#     suggests the same remedy (a larger smoothing coefficient n, eq. 5.11). Validation
#     (docs/validation/lakes.json, dx = 100 m, 25 h, mean of the last 2 h): 1b 0.114 m/s
#     (was 0.029; finite differences 0.124 at nu = 9.3 m^2/s, 0.148 at 1 m^2/s), 1c 0.084
#     m/s (was 0.025; 0.126 and 0.172), the kinetic energy changes 4 % (1b) and 36 % (1c)
#     between the last two 2-h windows. The previous commit's run of the same scene gave
#     0.108 and 0.063 m/s: the final state depends on round-off (the summation order
#     changed in between), because it is not the gyres' first steady state but what is
#     left after they weakened. Run on to 50 h (docs/validation/lakes_1c_50h.json, python
#     benchmarks/validation/lakes.py --dx 100 --hours 50 --cases 1c --no-reference --name
#     lakes_1c_50h --out docs/validation) 1c does not become steady but statistically
#     stationary: from 26 to 50 h its kinetic energy per unit mass fluctuates about 1.0e-3
#     m^2/s^2 (0.61-1.33e-3, the 10-25 h mean 1.13e-3; the 2-h means 0.72-1.19 of their
#     average), and the last 2 h still show two counter-rotating gyres, 0.084 m/s (KE change
#     1.6 % between the last two windows, by chance). In that run (benchmarks/validation/lake_modes.py RUN_DIR
#     prints each frame's streamfunction psi, mirror asymmetry and particle-scale noise)
#     both first reach the reference's strength, 1b psi = -73 m^2/s at 12 h (finite
#     differences -74 at nu = 9.3 m^2/s), 1c +-48 m^2/s and 0.14-0.15 m/s at 8-10 h (finite
#     differences +-39), then weaken, to -41 and -14/+12 in the last 2-h mean. In 1c the
#     mirror symmetry about x = Lx/2 breaks first: a mirror-antisymmetric particle-scale
#     mode grows from round-off (1e-12 of the flow at 3 h) by 20-160x per hour, largest at
#     the upwind end of the centre line (2-5x its rms), where the two return flows converge
#     and particles meet their mirror images (down to 0.45 dx apart by 8 h); it is 1 % of
#     the flow at 9 h, then the gyres wander and weaken. The continuum's double gyre is
#     stable: the finite-difference one kicked by an antisymmetric 0.02 m/s at 10 h is
#     symmetric again to 7e-5 at 25 h, at nu = 9.3 and 1 m^2/s (lake_modes.py --fd-kick 10
#     0.02 --nu 9.28). Resolution helps the weakened state, not the break: at dx = 50 m
#     (1600 particles, 51 min on the shared 2-core machine; python
#     benchmarks/validation/lakes.py --dx 50 --hours 25 --cases 1c --out DIR) the mode grows
#     faster (3000-5000x per hour, 2 % at 4.8 h), the gyres peak at +-46 at 10 h (finite
#     differences +-46 at that spacing's shear viscosity, 4.6 m^2/s) and weaken less, to
#     +-32: 0.122 m/s in the last 2 h against 0.148 (82 %), kinetic energy 5 % between the
#     last two windows. The validation stays at dx = 100 m: dx = 50 m costs ~8x per lake (2x
#     the steps, 4x the particles) and 1b has not been run there. 1b has no mirror symmetry
#     but weakens from 12 h too, when the particles have moved 1.4 km (rms) from their
#     start, half way round the gyre, carrying the volumes of their start depths into water
#     up to 1.5x deeper or shallower; the particle-scale noise rises from 0.009 to 0.014 m/s
#     between 8 and 10 h. What takes the gyres' strength after the break is not measured.
#     Open: the flat lake 1a decays to 1.5e-5 m/s by 13 h, then a particle-scale mode grows
#     ~3x per hour to 3.4e-3 m/s at 25 h: alternate lattice columns moving opposite ways
#     along the wind (66 % of the velocity energy at 24 h; mirror-antisymmetric, like 1c's
#     break). It is bounded: run on to 40 h it peaks at 2.9e-3 m/s (73 % of the energy) at
#     27.5 h, then falls apart within 2 h into a weak basin-scale flow that decays, 1.9e-4
#     m/s at 40 h (nauticle run cases/swe_lake.yaml --set dx=100 --set ab=0 --set
#     simulated_time=144000 --set print_interval=1800; it grew ~1-2 h later than in the
#     validation run, 2.6e-4 m/s at 24 h, from a different round-off seed); at dx = 200 m it
#     does not grow (1a decays to 5e-9 m/s at 60 h: nauticle run cases/swe_lake.yaml --set
#     dx=200 --set ab=0 --set simulated_time=216000 --set print_interval=1800); at eta = 2 a
#     growth from 5e-6 of ~1.7x per hour; not the time step: with dt = 22.58 s (c dt = dx)
#     it grows the same way, 6.3e-4 m/s at 25 h.
#     The cost: ~2.3x the pair terms per step, 1.5x fewer steps (dt follows H). Not the cause: the wind
#     stress (k_v |w|^2 = 4.04e-4 m^2/s^2 is Dean & Dalrymple's, the channel set-up matches
#     it within 1 %), the Manning term (n^2 g |v| v / b^(4/3), eq. 2.42), the diffusion's
#     shear viscosity (9 m^2/s slows the finite-difference gyre by only 17 %), the spin-up
#     time (the finite-difference solution is steady after ~8 h). Tried and
#     rejected: the surface gradient in difference form, -g sph_G00(b + z, m, b) (it
#     removes the error's b-proportional part, 1b reaches
#     0.12 m/s, but is not conservative: the flat lake 1a, which must stay at rest, gets a
#     spurious 0.02 m/s mean flow at dx = 200 m); a smaller alpha (0.02: 0.08 m/s and still
#     growing after 25 h, the pressure term pumping energy into the particle noise);
#   * closed shores are mirror walls (boundary: symmetric on both axes; the ghosts of the
#     vector v have its normal component flipped and the tangential kept; a vector field
#     must not be declared `symmetric: false`, which flips the whole ghost vector once more):
#     free slip, no flux, and the kernel sums are complete up to the shore (no wall particles,
#     no penalty force: with a truncated kernel the kernel-sum depth drops by ~half at a
#     penalty wall, a spurious shore gradient g db/dx far larger than the wind set-up
#     slope of 2e-5 that drives these flows). The square lake's shores are the domain walls;
#   * semi-implicit Euler (drift, depth, kick) with the fixed dt = cfl eta dx / sqrt(g h_max)
#     (one lax.scan per frame, differentiable). cfl = 0.5 (c dt/H = 0.5 at the deepest
#     point; the dam break uses 0.2) to reach the steady state in fewer steps: stable over
#     the 25 h runs. `nauticle plan --stability --set wy=0` (the lake at rest): a
#     perturbation grows by x1.038 per step over the first 20 steps, below the x1.1 of an
#     unstable step (it was infinite while magnitude(v) had a NaN derivative at v = 0).
# Narrow closed channel: --set dx=50 Ly=400 ab=0 wx=14.14 wy=0 (8 particles across, a flat
# 2 m bed, the wind along the channel; the mirror walls at y = 0, Ly make the flow 1-D).
# Lake at rest: --set wy=0.
#
# Outputs (every frame): diagnostics.txt = time, then [max |v| | passes of the last depth
# iteration | largest kernel radius over the smaller cell size (must stay <= 1)]; scene.h5
# holds r, v, b, z, m of every frame for `nauticle flowfield`.
simulation:
  case:
    workspace:
      constants:
        - g: 9.81
        - Lx: 2000          # lake length along x [m]
        - Ly: 2000          # lake length along y [m]
        - dx: 50            # particle spacing [m]
        - ab: 1             # table 5.1 alpha (0: flat bed)
        - bb: 1             # table 5.1 beta (1: linear, 2: V-shaped)
        - wx: 0             # wind 10 m above the surface [m/s]
        - wy: 14.14
        - W: sqrt(wx^2 + wy^2)
        - kv: if(lt(W, 5.6), 1.2e-6, 1.2e-6 + 2.25e-6*(1 - 5.6/max(W, 5.6))^2)
        - tramp: 3600       # wind ramp [s]
        - nman: 0.02        # Manning coefficient
        - alpha: 0.1        # artificial diffusion coefficient (eq. 5.8)
        - K: Wp52220        # Wendland C2, 2-D
        - S0: 1.0001624693097906  # dx^2 sum_j W over the lattice at H = eta dx/sqrt(S0)
        - eta: 3            # smoothing length over particle spacing, H = eta sqrt(m/b)
        - csx: Lx/max(floor(Lx/(3*eta*dx)), 1)   # kernel radius 2H <= cell: H may grow ~1.2x
        - csy: Ly/max(floor(Ly/(3*eta*dx)), 1)
        - hmax: 2 + ab
        - cfl: 0.5
        - tol: 1e-10        # depth iteration: relative change of the last pass
      variables:
        - dt: cfl*eta*dx/sqrt(g*hmax)
        - T: 0
        - nit: 0
      particle_system:
        domain:
          cell_size: csx|csy
          minimum: 0|0
          maximum: Lx/csx|Ly/csy
          boundary: symmetric|symmetric
        grid:
          gid: 0
          gpos: 0|0
          gsize: Lx|Ly
          gip_dist: dx|dx
      fields:
        - z: -2 - ab*abs(bb*elem(r, 0, 0)/Lx - (bb - 1))
        - b: -z
        - m: b*dx^2/S0
        - b_prev: 0
          print: false
        - H: eta*sqrt(m/b)
        - v: 0|0            # a vector: its ghosts are mirrored (normal component odd)
        - nu: 0
          print: false
        - sb: 1
          print: false
        - a: 0|0
          print: false
    equations:
      - drift: r = euler(r, v, dt)
      - bed: z = -2 - ab*abs(bb*elem(r, 0, 0)/Lx - (bb - 1))
      - reset: nit = 0
      - iterate:
          name: depth
          max_iterations: 60
          until: lte(fmax(abs(b - b_prev)), tol*fmax(b))
          equations:
            - keep: b_prev = b
            - radius: H = eta*sqrt(m/b)
            - kernel_sum: b = sph_S(1, m, 1, K, 2*H) + sph_X(z, m, b, K, 2*H)
            - count: nit = nit + 1
      - coefficient: nu = alpha*sqrt(g*b)*H
      - root: sb = sqrt(b)
      - acceleration: a = -g*(sph_G(1, m, 1, K, 2*H) + sph_G00(z, m, b, K, 2*H)) - nman^2*g*magnitude(v)*v/b^(4/3) + kv*W*min(T/tramp, 1)*(wx|wy)/b + (nu*sph_A(v, m, sb, K, 2*H) + sph_A(v, m*nu, sb, K, 2*H))/(2*sb)
      - kick: v = euler(v, a, dt)
      - clock: T = T + dt
  parameter_space:
    simulated_time: 90000
    print_interval: 900
  output:
    file: diagnostics.txt
    time: T
    data: fmax(magnitude(v))|nit|fmax(2*H)/min(csx, csy)
    condition: write_case
