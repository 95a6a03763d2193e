# Solitary wave from a wet-bed dam break: the dissertation's chapter-4 channel (fig. 4.2) as a
# 2-D vertical-plane SPH scene with penalty-force walls (eq. 2.59, docs/walls.md) at the bottom
# and both ends, and no wall particles.
#
#   Still water of depth H = 0.103 m over 0 < x < L (L: Lc rounded to whole spacings dx) and a
#   column of height H' = Hc (0.17 m; --set Hc=0.24) and length d = 0.13 m at the right end.
#   Gate removal: the column starts at rest beside the still water at t = 0, both with
#   hydrostatic density; the first step jitters every position by up to jit*dx (1e-3 dx) from
#   the seed rseed, so that runs with different seeds are realisations of the same flow.
#   Weakly compressible SPH as the dam-break draft: p = c^2 (rho - rho0), c = cfac sqrt(gH);
#   continuity with delta-SPH diffusion of rho + rho0 g y/c^2; sph_G11; artificial viscosity
#   alpha h c sph_A; semi-implicit Euler with dt = 0.25 h/c, h = 1.5 dx, Wendland kernel of
#   radius 2h. Walls: s = (fw c/dx)^2, critical damping, standoff dx/2.
#
# The collapse forms a solitary wave running to the left. crest.txt, every dout = 5 ms:
#   t | x, y of the highest particle at x < xw = L - 1 m (the dissertation's tracker)
#     | xh: the crest x as the centroid of the particles above half the crest height,
#     |     weighted by their height above it (continuous in the particle positions)
#     | eta: the water depth at xh (volume m/rho per unit length under a hat of half-width 2 dx)
#     | etaq: the same at x = 0.5 m (the still-water depth before the wave comes)
#     | the highest particle at the far wall.
#
# Checks: benchmarks/validation/solitary_wave.py (docs/validation/solitary_wave_10m.* and
# solitary_wave.*): crest speed c/sqrt(gH) against amplitude A/H, compared with c1 = 1 + A/2H
# (KdV) and c2 = c1 - 3A^2/20H^2 (Laitone), with the dissertation's moving average (0.1 s) and
# central differences (±0.1 s), run in the dissertation's channel (Lc = 10, from 4 m past the
# gate to 1.5 m before the far wall; the dissertation: 4-9 m past the gate) and with Lc = 5
# (from 2 m past the gate to 1.5 m before the far wall). Each point of the ladder is two
# realisations (jit = 1e-3, rseed = 1 and 2) pooled: one run's sigma_II is mostly scatter that
# depends on round-off (at H' = 0.17, H/dx = 10: 0.017-0.024 for three seeds, 0.032-0.041 for
# three unjittered runs that differ only in the frame length or in the compiled program).
# Measured with Lc = 5 (cfac = 20, crest tracker xh/eta; sigma_II, sigma_I: RMS deviations from c2 and c1
# over c0, pooled; bias_II: mean of c - c2; +-: the standard error over the two seeds):
#   H' = 0.24, H/dx = 8/10/13/15/20: A/H 0.28/0.32/0.35/0.38/0.43 (2.2/3.2/4.5/5.8/8.6 dx),
#     sigma_II 0.050/0.028/0.021/0.014/0.030 (+-0.0003/0.0015/0.0003/0.002/0.0007), bias_II
#     +0.048/+0.026/+0.017/+0.010/-0.012: decreasing up to H/dx = 15, where the over-damped
#     wave runs fast (closer to c1 than to c2 up to 13, to c2 at 15); at 20 the wave is still
#     forming at the window's start: the first two speeds lie 0.066-0.073 and 0.045-0.047 c0
#     below c2 (both seeds) while A/H falls from 0.49-0.50 to 0.38-0.39 across the window,
#     the rest within 0.02. A window from 2.5 m
#     past the gate (same runs) gives 0.056/0.031/0.025/0.019/0.010, falling at every step.
#   H' = 0.17, H/dx = 8/10/13/15/20: A/H 0.12/0.16/0.14/0.16/0.17 (1.0/1.6/1.8/2.4/3.5 dx),
#     sigma_II 0.041/0.019/0.016/0.018/0.013 (+-0.005/0.0015/0.002/0.003/0.0016), bias_II
#     -0.018/-0.006/+0.007/+0.005/+0.000: the 13 -> 15 step is within the standard error; at
#     13 and 15 the speeds lie below c2 early in the window and above it late (the wave still
#     forming near the gate, the raised water ahead near the far wall, below), not at random.
#     A power-law fit over the ladder gives sigma_II ~ (H/dx)^-p with p = 1.07 +- 0.36
#     (H' = 0.24: 0.70 +- 0.64, pulled by H/dx = 20).
#   Unjittered (jit = 0, the lattice start; one run each, earlier): H' = 0.24 0.050/0.027/
#     0.012/0.010, H' = 0.17 0.052/0.032/0.033/0.019, the crest slower (H' = 0.17, H/dx =
#     10: bias_II -0.027 to -0.030 in all three lattice runs, -0.003 to -0.017 jittered).
#   The dissertation's sigma_II (H/dx = 52-105): 0.002-0.012.
# What limits the measurement (runs with Lc = 3 and 5; the channel length does not change the
# wave before the end: Lc = 3 and 5 agree to 0.02 in A/H over 1-2.3 m past the gate):
#   - near the gate the wave is still forming. The less dissipative the run, the taller its
#     crest there for the same speed (H' = 0.24, 1.0 m past the gate: A/H 0.49/0.55/0.63
#     at H/dx = 10/13/15, all at c ~ 1.17-1.21 c0), so c - c2 falls to -0.08 c0 at H/dx = 15;
#     the crest then decays towards c2 (within 0.01 by ~2.2 m at H/dx = 13-15). A window from
#     1.2 m past the gate mixes this in and sigma_II does not fall (1.2 m to 0.6 m before the
#     wall, Lc = 5: 0.027/0.020/0.032 at H/dx = 10/13/15; with Lc = 3, the earlier 1.2-2.4 m
#     window: H' = 0.24 0.028/0.018/0.051, H' = 0.17 0.032/0.038/0.026).
#   - ahead of the crest the water rises by a few mm more than 1 m ahead (at x = 0.5 m: 2-4 mm
#     with the crest 0.6 m away at Lc = 3, 6-7 mm at Lc = 5; a KdV tail of the same amplitude
#     gives < 0.5 mm), about the same at H/dx = 10-15, cfac = 40, or alpha and delta doubled.
#     The SPH crest carries the column's whole excess volume (H' = 0.24, H/dx = 10: 170-190
#     cm^2 within 0.5 m of the crest; the column's 178 cm^2) where a KdV wave of its height
#     holds 150-163 cm^2: it is broader than a solitary wave of its height. When the raised
#     water reaches the far wall (its level up 2 mm with the crest 1.2-1.6 m away at Lc = 5,
#     0.9-1.1 m at Lc = 3) the crest then runs 0.03-0.05 c0 faster than c2 (the H' = 0.17
#     cap tracker fails there altogether), hence the window's end 1.5 m before the wall.
#   - the dissertation's 10 m channel (Lc = 10, window from 4 m past the gate to 1.5 m before
#     the far wall; `--nH 8 10 13 20 --Lc 10 --start 4 --cached-only`, two seeds, one at
#     H/dx = 20): sigma_II falls at every step for both columns, H' = 0.17 0.212/0.139/0.107/
#     0.065 (+-0.011/0.004/0.002/-, order 1.25 +- 0.11), H' = 0.24 0.174/0.112/0.056/0.039
#     (+-0.044/0.012/0.002/-, order 1.65 +- 0.29), but the crest decays on the way (H' = 0.17:
#     A/H 0.055/0.077/0.072/0.103, i.e. 0.4-2 dx; H' = 0.24: 0.145/0.163/0.180/0.253) and runs
#     faster than c2 of its height (bias_II +0.157/+0.123/+0.098/+0.061 and +0.088/+0.070/
#     +0.050/+0.038): the deviation is mostly that bias, 3-18 times the dissertation's
#     largest (0.012). At H/dx = 20 a run takes 40-57 min alone (3,910 and 4,460 s beside
#     other work).
#   - sound speed: at H/dx = 13, H' = 0.24 (Lc = 3), cfac = 20 with alpha = 0.04 and
#     delta = 0.2 (the alpha h c and delta h c of cfac = 40) gives the cfac = 40 run's wave
#     (A/H within 0.03 at 1 m and 0.01 past 1.4 m, c - c2 alike; 1.2-2.4 m: sigma_II 0.014, 0.019,
#     bias_II +0.007 and +0.013, against 0.018 and -0.012 with cfac = 20): the earlier cfac
#     = 20 -> 40 change of the speed deficit was the dissipation's, not the compressibility's
#     (halving dt changed the deficit by 0.3 %).
#   - the dissertation's highest-particle tracker jumps between surface particles a few dx
#     apart (and to other crests): pooled sigma_II 0.027-0.143, 1.5-5x the centroid's (0.24:
#     0.143/0.092/0.083/0.027; 0.17: 0.062/0.055/0.080/0.049). Least-squares slopes over the
#     same samples instead of central differences change the centroid's sigma_II by < 0.005.
# Cost (2 CPU cores, idle, one realisation): Lc = 5, H/dx = 8: ~3200 particles, 17761 steps,
# 37-45 s; 10: ~5000, 22191 steps, 78-88 s; 13: ~8400, 28861 steps, 165-190 s; 15: 11100-11300,
# 33291 steps, 206-263 s (earlier, on a loaded machine: 2-7x as long). Lc = 10: H/dx = 8 ~6300
# particles, 37549 steps, 127-143 s; 10: ~9800, 46901 steps, 274-313 s; 13: ~16600, 60929
# steps, 613-670 s (while other work ran). Lc = 3, nH = 12 (the defaults): 4320 particles,
# 14829 steps, 80-115 s (loaded).
simulation:
  case:
    workspace:
      constants:
        - g: 9.81
        - rho0: 1000
        - H: 0.103                 # still-water depth, m
        - Hc: 0.17                 # water column height H' behind the gate (0.17 or 0.24)
        - dc: 0.13                 # column length d
        - Lc: 3                    # channel length (the dissertation's is 10 m)
        - nH: 12                   # particle rows over the depth H
        - dx: H/nH
        - nx: floor(Lc/dx + 0.5)   # lengths rounded to whole particle spacings
        - L: nx*dx
        - nd: floor(dc/dx + 0.5)
        - nc: floor((Hc - H)/dx + 0.5)
        - Htop: H + nc*dx
        - h: 1.5*dx
        - csize: 2*h
        - cfac: 20                 # sound speed over sqrt(gH)
        - c: cfac*sqrt(g*H)
        - mass: rho0*dx^2
        - alpha: 0.02
        - delta: 0.1
        - gvec: 0|-g
        - dw: dx/2                 # penalty walls (docs/walls.md): standoff,
        - fw: 0.5                  # wall frequency sqrt(s) = fw c/dx,
        - s: (fw*c/dx)^2           # stiffness per unit mass (rest sag of the wall row dx/100),
        - kw: 2*sqrt(s)            # critical damping,
        - nB: 0|1                  # and the normals of the bottom y = 0,
        - nL: 1|0                  # the far end x = 0
        - nR: -1|0                 # and the column's end x = L
        - xw: L - 1                # the crest is searched at x < xw (away from the collapse)
        - dout: 0.005              # crest output interval, s
        - bw: 2*dx                 # half-width of the hat that measures the depth
        - xq: 0.5                  # a depth gauge ahead of the wave
        - jit: 1e-3                # initial jitter of every position, over dx, drawn from
        - rseed: 1                 #   the seed rseed (realisations: rseed = 1, 2, 3, ...)
        - Tend: (L - 0.5)/sqrt(g*H)/1.05   # the H' = 0.17 crest is ~0.5 m from x = 0
      variables:
        - dt: 0.25*h/c
        - T: 0
        - tnext: 0
        - wout: 0
        - yc: 0                    # y of the highest particle at x < xw
        - xc: 0                    # its x
        - ylev: 0                  # the highest particle at the far end wall
        - xh: 0                    # crest x: centroid of the cap above half the crest height
        - eta: 0                   # water depth at xh (volume m/rho per unit length)
        - etaq: 0                  # water depth at xq
      particle_system:
        domain:
          cell_size: csize|csize
          minimum: -2|-2
          maximum: floor(L/csize)+3|floor(2*Htop/csize)+2
          boundary: cutoff|cutoff
        grid:                      # the still water over the whole channel
          gid: 0
          gpos: 0|0
          gsize: L|H
          gip_dist: dx|dx
        grid:                      # the column above it, at the right end (gate at x = L - d)
          gid: 1
          gpos: L - nd*dx|H
          gsize: nd*dx|nc*dx
          gip_dist: dx|dx
      fields:
        - v: 0|0
        - a: 0|0
        - aw: 0|0
        - rho: rho0 + rho0*g*(if(gt(elem(r,0,0), L - nd*dx), Htop, H) - elem(r,1,0))/c^2
        - rho_dot: 0
        - p: c^2*(rho - rho0)
    equations:
      - perturb: r = r + jit*dx*(rand(-1,1)|rand(-1,1))
        condition: lt(T, dt/2)   # the first step only
      - cont: rho_dot = -rho*sph_D00(v,mass,rho,Wp52220,2*h) + delta*h*c*sph_L0(rho + rho0*g*elem(r,1,0)/c^2,mass,rho,Wp52220,2*h)
      - irho: rho = euler(rho,rho_dot,dt)
      - eos: p = c^2*(rho - rho0)
      - wall: aw = if(gt(dw - elem(r,1,0), 0), s*(dw - elem(r,1,0)) - kw*elem(v,1,0), 0)*nB + if(gt(dw - elem(r,0,0), 0), s*(dw - elem(r,0,0)) - kw*elem(v,0,0), 0)*nL + if(gt(dw - L + elem(r,0,0), 0), s*(dw - L + elem(r,0,0)) + kw*elem(v,0,0), 0)*nR
      - acc: a = -sph_G11(p,mass,rho,Wp52220,2*h)/rho + alpha*h*c*sph_A(v,mass,rho,Wp52220,2*h) + gvec + aw
      - vel: v = euler(v,a,dt)
      - pos: r = euler(r,v,dt)
      - clock: T = T + dt
      - flag: wout = gte(T, tnext - dt/2)
      - next: tnext = tnext + wout*dout
      - crest_y: yc = fmax(if(lt(elem(r,0,0), xw), elem(r,1,0), -1))
      - crest_x: xc = fmax(if(and(lt(elem(r,0,0), xw), gte(elem(r,1,0), yc)), elem(r,0,0), -1))
      - level: ylev = fmax(if(lt(elem(r,0,0), 4*dx), elem(r,1,0), -1))
      - crest_c: xh = fsum(max(elem(r,1,0) - (yc + H - dx/2)/2, 0)*lt(elem(r,0,0), xw)*elem(r,0,0))/max(fsum(max(elem(r,1,0) - (yc + H - dx/2)/2, 0)*lt(elem(r,0,0), xw)), 1e-30)
      - depth_c: eta = fsum(mass/rho*max(1 - abs(elem(r,0,0) - xh)/bw, 0))/bw
      - depth_q: etaq = fsum(mass/rho*max(1 - abs(elem(r,0,0) - xq)/bw, 0))/bw
  parameter_space:
    simulated_time: Tend
    print_interval: 0.1
    seed: rseed
  output:
    file: crest.txt
    time: T
    data: xc;yc;xh|eta;etaq;ylev
    condition: wout
