# Dam break with a refinement zone at the downstream bottom corner (the dissertation's section
# 3.3.3, figures 3.9-3.11): cases/dam_break.yaml (Lobovsky et al. 2014: a column A x H =
# 0.6 m x 0.3 m released in a tank 1.61 m long; read its header for the method) at the coarse
# resolution H/dx = 20, with dynamic splitting of the fluid particles that enter the zone and
# triplet merging (3 -> 2) of the refined ones that leave it.
#
# The zone: the rectangle x > Lt - Lz, y < Hz (Lz = 0.2 m, Hz = 0.1 m: the corner where the
# surge hits the downstream wall, with the four pressure sensors at y = 3, 15, 30, 80 mm).
#
# Splitting (features section 5.2), as the dissertation's run: nd = 4 daughters (parent: 0),
# smoothing ratio alpha = 0.5 (1/sqrt(nd)), masses m/4.
#   * walls (gid 1): the frozen wall particles inside the zone (the bottom wall's three layers
#     under x > Lt - Lz and the downstream wall's below y < Hz) split once, in the first step,
#     "kept constant to form a uniform grid in the rigid wall": rotation pi/4 and separation
#     e = dx/(2 sqrt(2) h0) put the four daughters of a lattice particle at (+-dx/4, +-dx/4),
#     so the zone's walls are the fine lattice (spacing dx/2, six layers: the same 3 dx
#     thickness, which covers the coarse support too).
#   * fluid (gid 0): a coarse particle (m > 0.7 m0) inside the zone splits, "rotated randomly
#     in the fluid" (the default rotation rand(-pi,pi)), with the same separation (the fine
#     lattice's nearest-neighbour offset dx/(2 sqrt 2); the dissertation's e = 0.4 is relative
#     to its own h).
# Merging (features section 5.4), as the dissertation: a refined fluid particle (m < 0.66 m0:
# the masses m0/4, 3/8 m0 and 9/16 m0 of up to two merges) becomes a merge candidate once it
# is farther than dx (the coarse spacing) outside the zone, with its two nearest such particles
# closer than dx as partners. Three become two of half their mass, so the masses return towards
# m0 in steps of 3/2 (27/32 m0 after three generations; not exactly m0). A particle of mass
# 3/8 or 9/16 m0 that re-enters the zone is not split again (m < 0.7 m0).
#
# Choices of this scene that the original does not make (as cases/taylor_green_refined.yaml):
#   1. h = h0 sqrt(min(m/m0, 1)) and mf = m fl before the equations: every particle keeps the
#      validated smoothing ratio h/dx = 1.5 (the merger's Gaussian radius is not tied to the
#      mass), and mf, the fluid mass that the Shepard sums use, follows the splits and merges
#      (both blocks copy every other field). The SPH operators take the per-particle support
#      2h and use the pair's mean, (2 h_i + 2 h_j)/2.
#   2. The fluid splitter and the merger act every `every` = 5 steps (the original: every
#      step): a step in which particles split or merge rebuilds the neighbour list. In 5 steps
#      (dt = 82 us at H/dx = 20) a particle at 5 m/s moves 2 mm = 0.14 dx, so a split lands
#      at most that far inside.
#      `every: 1` gives the original's schedule.
#   3. The step is fixed at dt = 0.25 hf/c with hf = h0/2 (the fine resolution's step) from
#      the start: the zone's walls are fine from the first step.
# The pressure sensors (sensors.txt, as in dam_break.yaml) use the fine support 2 hf, the
# uniform H/dx = 40 run's, since the particles around them are the fine ones. particles.txt
# holds the live particle count and the total fluid mass at every frame (the splits and
# merges so far are the run's counters: state.counters["merged"], ["next_id"]).
#
# Checks (benchmarks/validation/dam_break_refined.py, docs/validation/dam_break_refined.*;
# the conservation and placement checks in tests/physics/test_dam_break_refined.py): runs
# stably with a bounded particle count; the sensor-1 pressure rise and plateau against the
# experiment and the uniform H/dx = 20 and 40 runs. Measured to t* = 5.5: finite throughout,
# 69 wall and 212 fluid splits, 288 merges (none skipped), 1379 -> 1934 live particles, fluid
# mass constant to 1.6e-16; sensor 1 rises at t* = 2.70 (uniform H/dx 20: 2.66, 40: 2.58,
# experiment 2.44) and its plateau over t* in [3, 5] is 0.67 rho g H (20: 0.75, 40: 0.67,
# experiment 0.72); the impact peak (~1.3 rho g H at t* = 2.8) is well below both uniform
# runs' (~2.3).
# The low peak (experiments from a checkpoint at t* = 2.2, sensor 1 filtered as the script,
# peak before t* = 3): not the splitting lag (every 1: 1.35, every 5: 1.29), not the probe
# (every step sampled and filtered alike in all runs; its radius 2 hf is the H/dx = 40 run's,
# 2 h0 gives less, 1.1; the value is the walls' extrapolated pressure in every run), not the
# time step or the h/mf machinery (this scene with both splitters off: 2.45, uniform H/dx 20:
# 2.31), not the daughters' rotation (pi/4, lattice-aligned: 1.21), and the jet arrives as
# in the uniform H/dx = 20 run (front and zone speeds alike). Any resolution change at the
# corner lowers it: zone walls split with the fluid kept coarse 1.50, fluid split with the
# walls kept coarse 1.36 (1.64 later, at t* = 2.95). The split daughters are over-packed for the volume m/rho they
# carry: sum_j (m_j/rho_j) W_ij over the zone's fluid has median 1.10-1.15 and 90th percentile
# 1.31-1.43 (uniform H/dx 40: 0.94-0.98 and <= 1.02), already at the first splits, with any
# rotation: the fixed +-dx/4 pattern fits a lattice parent (1.005) but not the jet's distorted
# coarse particles (parents 0.95, daughters 1.10, 90th percentile 1.34). Their density,
# copied from the parent (features 5.2), does not see it (1 % of density is 4 rho g H), so at
# the impact more fluid crowds into the corner (13-21 fine particles in the 3 x 3 cm box
# against 11-15 at H/dx 40) at a lower pressure (fluid there at most ~3 rho g H against
# ~5), and after it fluid particles enter the zone's walls (3-4 mm by t* = 3.05; 26 mm with the
# pi/4 rotation; the uniform runs: none). Spreading the fluid's daughters wider (offset
# 0.45 dx instead of dx/(2 sqrt 2) = 0.354 dx, eps = 0.3, the walls' lattice kept) lowers the
# jet daughters' over-packing (the checkpoint's particles split offline: median 1.04, 90th
# percentile 1.25) and the peak rises to 2.1 at t* = 2.74, fluid entering the walls at most
# briefly (about one particle near t* = 2.85): the packing is the cause. The packing criterion
# is flat (a lattice parent: best at 0.354 dx; the run's coarse bulk: 0.43-0.5 dx; the jet:
# ~0.5 dx), so the scene keeps the lattice offset rather than pick one after seeing the peak;
# open: a split that follows the parent's local spacing, or a relaxation after the split,
# and then the full validation run.
simulation:
  case:
    workspace:
      constants:
        - Lt: 1.61          # tank length [m]
        - Ht: 0.6           # wall height [m]
        - H: 0.3            # column height [m]
        - A: 0.6            # column width [m]
        - nH: 20            # particles over the column height (coarse)
        - dx: H/nH
        - h0: 1.5*dx        # the coarse smoothing length
        - hf: h0/2          # the refined particles' smoothing length
        - csize: 2*h0
        - g: 9.81
        - gvec: 0|-g
        - rho0: 1000
        - c: 20*sqrt(g*H)
        - m0: rho0*dx^2     # the coarse mass
        - alpha: 0.02       # artificial viscosity
        - delta: 0.1        # delta-SPH density diffusion
        - Lz: 0.2           # the refinement zone: x > Lt - Lz, y < Hz
        - Hz: 0.1
        - every: 5          # the fluid splitter and the merger act every `every` steps
        - eps: dx/(2*sqrt(2)*h0)
        - slots: 2400       # particle slots (1379 coarse particles at the start)
      variables:
        - dt: 0.25*hf/c
        - T: 0
        - nstep: 0
      particle_system:
        domain:
          cell_size: csize|csize
          minimum: -2|-2
          maximum: floor(Lt/csize)+3|floor(1.5*Ht/csize)+2
          boundary: cutoff|cutoff
        grid:               # the water column
          gid: 0
          gpos: 0|0
          gsize: A|H
          gip_dist: dx|dx
        grid:               # bottom wall, three layers
          gid: 1
          gpos: -3*dx|-3*dx
          gsize: Lt+6*dx|3*dx
          gip_dist: dx|dx
        grid:               # upstream wall
          gid: 1
          gpos: -3*dx|0
          gsize: 3*dx|Ht
          gip_dist: dx|dx
        grid:               # downstream wall
          gid: 1
          gpos: Lt|0
          gsize: 3*dx|Ht
          gip_dist: dx|dx
        capacity: slots
      fields:
        - fl: eq(gid,0)     # 1 for fluid, 0 for wall particles
          print: false
        - m: m0
        - h: h0
        - mf: m0*fl         # the fluid's mass: sums over fluid neighbours only
          print: false
        - a: 0|0
        - v: 0|0
        - rho: rho0 + fl*rho0*g*(H-elem(r,1,0))/c^2
        - rho_dot: 0
        - p: c^2*(rho-rho0)
    equations:
      - smoothing: h = h0*sqrt(min(m/m0,1))
      - fluid_mass: mf = m*fl
      - continuity: rho_dot = -rho*sph_D00(v,m,rho,Wp52220,2*h) + delta*h*c*sph_L0(rho+rho0*g*elem(r,1,0)/c^2,mf,rho,Wp52220,2*h)
        condition: fl
      - density: rho = euler(rho,rho_dot,dt)
        condition: fl
      - state: p = c^2*(rho-rho0)
        condition: fl
      - wall_pressure: p = (sph_S(p,mf,rho,Wp52220,2*h) + rho0*transpose(gvec)*(r*sph_S(1,mf,rho0,Wp52220,2*h) - sph_S(r,mf,rho0,Wp52220,2*h)))/max(sph_S(1,mf,rho,Wp52220,2*h),1e-9)
        condition: not(fl)
      - wall_density: rho = rho0 + p/c^2
        condition: not(fl)
      - acceleration: a = -sph_G11(p,m,rho,Wp52220,2*h)/rho + alpha*h*c*sph_A(v,m,rho,Wp52220,2*h) + gvec
        condition: fl
      - velocity: v = euler(v,a,dt)
        condition: fl
      - position: r = euler(r,v,dt)
        condition: fl
      - clock: T = T + dt
      - count: nstep = nstep + 1
  splitter:                 # the zone's walls, once
    condition: and(and(not(fl),eq(nstep,0)),and(gt(elem(r,0,0),Lt-Lz),lt(elem(r,1,0),Hz)))
    daughters: 4
    parent: 0
    smoothing_ratio: 0.5
    separation_parameter: eps
    rotation: pi/4
    radius_field: h
    mass_field: m
  splitter:                 # fluid entering the zone
    condition: and(and(fl,gt(m,0.7*m0)),and(and(gt(elem(r,0,0),Lt-Lz),lt(elem(r,1,0),Hz)),eq(mod(nstep,every),0)))
    daughters: 4
    parent: 0
    smoothing_ratio: 0.5
    separation_parameter: eps
    radius_field: h
    mass_field: m
  merger:                   # refined fluid farther than dx outside the zone
    condition: and(and(fl,lt(m,0.66*m0)),and(or(lt(elem(r,0,0),Lt-Lz-dx),gt(elem(r,1,0),Hz+dx)),eq(mod(nstep,every),0)))
    neighbor_condition: and(and(fl,lt(m,0.66*m0)),or(lt(elem(r,0,0),Lt-Lz-dx),gt(elem(r,1,0),Hz+dx)))
    max_neighbor_distance: dx
    radius_field: h
    mass_field: m
    velocity_field: v
  parameter_space:
    simulated_time: 1.224   # t sqrt(g/H) = 7
    print_interval: 0.05
  output:
    file: levels.txt
    time: T
    data: fmax(if(and(fl,lt(abs(elem(r,0,0)-0.3),dx)),elem(r,1,0)+dx/2,0));fmax(if(and(fl,lt(abs(elem(r,0,0)-0.865),dx)),elem(r,1,0)+dx/2,0))|fmax(if(and(fl,lt(abs(elem(r,0,0)-1.114),dx)),elem(r,1,0)+dx/2,0));fmax(if(and(fl,lt(abs(elem(r,0,0)-1.3625),dx)),elem(r,1,0)+dx/2,0))|fmax(fl*elem(r,0,0))+dx/2;0
    condition: true
  output:
    file: sensors.txt
    time: T
    data: probe(p,Lt|0.003,2*hf,Wp52220);probe(p,Lt|0.015,2*hf,Wp52220)|probe(p,Lt|0.03,2*hf,Wp52220);probe(p,Lt|0.08,2*hf,Wp52220)
    condition: true
  output:
    file: particles.txt
    time: T
    data: numparticles|fsum(fl*m)
    condition: write_case
