# Taylor-Green vortex decay with a refined region (the dissertation's section 3.3.2,
# figures 3.6-3.8): cases/taylor_green_coarse.yaml (L/dx = 50, the validated equations) with
# dynamic splitting of the particles that enter a fixed square and triplet merging (3 -> 2)
# of the refined particles that leave it.
#
# The region: the square |x| < w, |y| < w (w = 0.2, 16 % of the box) around the origin, the
# stagnation point between the four vortices. Its flow is a saddle (v ~ 2 pi (x, -y)): coarse
# particles stream in through the top and bottom edges and refined ones out through the left
# and right edges, so splitting and merging go on all the time (a square around a vortex
# centre would keep most refined particles circling inside it).
#
# Splitting (features section 5.2), as the dissertation's run: nd = 4 daughters (parent: 0),
# alpha = 0.5, equal masses m/4 (the fine run's mass) and radii alpha h (the fine run's h).
# The separation: the dissertation's e = 0.3 is relative to its h = csize/2 ~ 1.05 dx
# (appendix A.2), an offset 0.31 dx, close to the fine lattice's dx/(2 sqrt 2) = 0.354 dx;
# this scene's validated h is 1.5625 dx, so e = dx/(2 sqrt(2) h) = 0.226 and rotation pi/4
# put the daughters of a coarse lattice particle exactly on the fine lattice.
# Merging (features section 5.4): as the dissertation's dam break, a refined particle
# (m < 0.66 m0: the masses m0/4, 3/8 m0 and 9/16 m0 of up to two merges) becomes a merge
# candidate once it is farther than dx (the coarse spacing) outside the square, with its two
# nearest such particles closer than dx as partners. Three refined particles become two
# of half their mass, so the masses return towards m0 in steps of 3/2 (not exactly to m0).
#
# Two choices of this scene that the original does not make:
#   1. h = h0 sqrt(min(m/m0, 1)) before the equations: the smoothing ratio h/dx of the
#      validated scene for every mass. The merger's own radius (the Gaussian density match
#      at the centre of mass) is not tied to the mass: for three fine lattice particles
#      (an L, a line, a triangle) it is 1.63, 1.03 and 1.39 times theirs with radius_field h,
#      1.06, 1.14 and 1.04 times with the support 2h, where sqrt(3/2) = 1.22 keeps h/dx;
#      a growth of 6 % per merge leaves a support of 2.3 spacings after two merges, the
#      clumping regime of the appendix A.2 scene. The cap keeps every support within the
#      cell size (the neighbour search radius).
#   2. The splitter and the merger act every `every` = 10 steps (the original: every step),
#      chosen when a step with splits or merges rebuilt the neighbour list; in 10 steps a
#      particle moves < 0.1 dx, so a split lands at most that far inside the square. Such a
#      step now patches the list instead, and `every: 1` (the original's schedule) costs
#      1.15 times a step with idle blocks, `every: 10` 1.03 times (benchmarks/apr_cost.py,
#      docs/benchmarks/apr_cost.json); the checks below were measured with `every: 10`.
# The time step follows the smallest h (the fine run's dt once particles are split).
#
# Checks (benchmarks/validation/tgv_refined.py, docs/validation/tgv_refined.json; the
# conservation and placement checks in tests/physics/test_tgv_refined.py): |E/E0 - exact|
# against the uniform coarse (L/dx = 50) and uniform fine (L/dx = 100) runs. Measured to
# t = 1 (float64, 2 shared cores): at t = 1 it is 0.0017, between coarse 0.0147 and fine
# 0.0005 (whose error crosses zero at t ~ 0.9); its largest value over the frames, 0.0031,
# is below both (coarse 0.0180, fine 0.0056), so "between" holds at the end only. Most of
# the coarse run's error is its time step: the coarse scene at the fine run's dt (which
# this run takes) has 0.0061 at most and 0.0012 at t = 1. 1553 splits, 2970 merges
# (6 skipped), 2500 -> 3832 -> 4189 live particles, mass to 3e-16; 1235 s wall (190 ms per
# step, 3x the fine run's: its neighbour rows are sized for fine particles within the
# coarse radius), one compile (19 s).
simulation:
  case:
    workspace:
      constants:
        - L: 1
        - dx: L/50
        - csize: L/2/floor(L/2/(dx*3.1))
        - rho0: 1000
        - c: 20
        - h0: csize/2
        - m0: dx^2*rho0
        - nu: 0.005
        - E0: rho0*L^2/4
        - w: 0.2*L
        - every: 10
        - eps: dx/(2*sqrt(2)*h0)
        - slots: 4500
      variables:
        - dt: 0.0001
        - T: 0
        - nstep: 0
      particle_system:
        domain:
          cell_size: csize|csize
          minimum: -L/2/csize|-L/2/csize
          maximum: L/2/csize|L/2/csize
          boundary: periodic|periodic
        grid:
          gid: 0
          gpos: -L/2|-L/2
          gsize: L|L
          goffset: 0|0
          gip_dist: dx|dx
        capacity: slots
      fields:
        - a: 0|0
        - x: elem(r,0,0)
        - y: elem(r,1,0)
        - v: sin(2*pi*x)*cos(2*pi*y)|-cos(2*pi*x)*sin(2*pi*y)
        - rho: rho0
        - rho_dot: 0
        - p: 0
        - dC: 0|0
        - delta_r: 0|0
        - m: m0
        - h: h0
    equations:
      - hm: h=h0*sqrt(min(m/m0,1))
      - cont: rho_dot=-rho*sph_D00(v,m,rho,Wp52220,2*h)
      - irho0: rho=euler(rho,rho_dot,dt)
      - EOS0: p=c^2*(rho-rho0)+1000
      - acc0: a=-1/rho*sph_G11(p,m,rho,Wp52220,2*h)
      - acc1: a=a+nu*sph_L0(v,m,rho,Wp52220,2*h)
      - dC0: dC=sph_G(1,m,2*rho,Wp32220,2*h)
      - dC1: dC=dC+sph_T(h,-0.5,m/rho,1,Wp32220,2*h)
      - delta_r: delta_r=-0.1/c*2*h^2*dC
      - vel0: v=euler(v,a,dt)
      - pos0: r=euler(r,v,dt)+delta_r
      - clock: T=T+dt
      - count: nstep=nstep+1
      - new_dt: dt=0.2*min(sqrt(fmin(h/(magnitude(a)+0.001))),fmin(h/c))
  splitter:
    condition: and(and(lt(abs(elem(r,0,0)),w),lt(abs(elem(r,1,0)),w)),and(gt(m,0.7*m0),eq(mod(nstep,every),0)))
    daughters: 4
    parent: 0
    smoothing_ratio: 0.5
    separation_parameter: eps
    rotation: pi/4
    radius_field: h
    mass_field: m
  merger:
    condition: and(gt(max(abs(elem(r,0,0)),abs(elem(r,1,0))),w+dx),and(lt(m,0.66*m0),eq(mod(nstep,every),0)))
    neighbor_condition: and(gt(max(abs(elem(r,0,0)),abs(elem(r,1,0))),w+dx),lt(m,0.66*m0))
    max_neighbor_distance: dx
    radius_field: h
    mass_field: m
    velocity_field: v
  parameter_space:
    simulated_time: 2
    print_interval: 0.05
  output:
    data: fsum(m*transpose(v)*v)/2/E0
    time: T
    file: energy.txt
    condition: write_case
  output:
    data: numparticles
    time: T
    file: particles.txt
    condition: write_case
