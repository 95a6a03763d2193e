# Solitary wave from a wet-bed dam break: the dissertation's chapter-4 channel (fig. 4.2) as a
# 2-D vertical-plane SPH scene with penalty-force walls (eq. 2.59, docs/walls.md) at the bottom
# and both ends, and no wall particles.
#
#   Still water of depth H = 0.103 m over 0 < x < L (L: Lc rounded to whole spacings dx) and a
#   column of height H' = Hc (0.17 m; --set Hc=0.24) and length d = 0.13 m at the right end.
#   Gate removal: the column starts at rest beside the still water at t = 0, both with
#   hydrostatic density. Weakly compressible SPH as the dam-break draft: p = c^2 (rho - rho0),
#   c = cfac sqrt(gH); continuity with delta-SPH diffusion of rho + rho0 g y/c^2; sph_G11;
#   artificial viscosity alpha h c sph_A; semi-implicit Euler with dt = 0.25 h/c, h = 1.5 dx,
#   Wendland kernel of radius 2h. Walls: s = (fw c/dx)^2, critical damping, standoff dx/2.
#
# The collapse forms a solitary wave running to the left. crest.txt, every dout = 5 ms:
#   t | x, y of the highest particle at x < xw = L - 1 m (the dissertation's tracker)
#     | xh: the crest x as the centroid of the particles above half the crest height,
#     |     weighted by their height above it (continuous in the particle positions)
#     | eta: the water depth at xh (volume m/rho per unit length under a hat of half-width 2 dx)
#     | etaq: the same at x = 0.5 m (the still-water depth before the wave comes)
#     | the highest particle at the far wall.
#
# Checks: benchmarks/validation/solitary_wave.py (docs/validation/solitary_wave.*): crest speed
# c/sqrt(gH) against amplitude A/H, compared with c1 = 1 + A/2H (KdV) and c2 = c1 - 3A^2/20H^2
# (Laitone), with the dissertation's moving average and central differences, in the window
# 1.2-2.4 m past the gate. Measured (Lc = 3, cfac = 20, crest tracker xh/eta; RMS deviations
# sigma_II from c2 and sigma_I from c1, over c0):
#   H' = 0.17, H/dx = 10/13/15: A/H 0.19/0.18/0.21, c/c0 1.091/1.060/1.073 against c2
#     1.092/1.085/1.098; sigma_II 0.032/0.038/0.026, sigma_I 0.032/0.041/0.032.
#   H' = 0.24, H/dx = 10/13/15: A/H 0.42/0.46/0.52, c/c0 1.202/1.186/1.176 against c2
#     1.181/1.198/1.221; sigma_II 0.028/0.018/0.051, sigma_I 0.022/0.048/0.092.
#   c2 is closer than c1 in 5 of the 6 runs, but the deviation does not shrink with resolution
#   here (the dissertation's H/dx was 52-105): the SPH wave is 1-4 % slower than c2 at
#   H/dx >= 13, and the larger wave's speed stays ~1.18 c0 while its crest grows with resolution.
#   The deficit depends on the sound speed, not on dt. Speed fitted over the window against c2
#   at the mean amplitude (highest particle): nH = 12, H' = 0.17: c/c2 - 1 = -1.7 % (cfac = 20),
#   -0.5 % (cfac = 40), -1.4 % (cfac = 20, dt halved); nH = 13: H' = 0.17 -2.2 % -> -1.2 % and
#   H' = 0.24 -1.9 % -> +0.5 % from cfac = 20 to 40 (which also doubles alpha h c and delta h c;
#   not separated). The highest particle's x jumps between surface particles a few dx apart:
#   its speeds scatter 1.5-3x more than the centroid's.
# Cost: nH = 12, Lc = 3 (the defaults): 4320 particles, 14829 steps, 80-115 s on 2 shared CPU
# cores; nH = 15: 6745 particles, 18505 steps, ~520 s (load ~7).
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
  output:
    file: crest.txt
    time: T
    data: xc;yc;xh|eta;etaq;ylev
    condition: wout
