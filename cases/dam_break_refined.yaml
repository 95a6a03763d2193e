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
# Choices of this scene that the original does not make (1-3 as cases/taylor_green_refined.yaml):
#   1. h = h0 sqrt(min(m/m0, 1)) and mf = m fl before the equations: every particle keeps the
#      validated smoothing ratio h/dx = 1.5 (the merger's Gaussian radius is not tied to the
#      mass), and mf, the fluid mass that the Shepard sums use, follows the splits and merges
#      (both blocks copy every other field). The SPH operators take the per-particle support
#      2h and use the pair's mean, (2 h_i + 2 h_j)/2.
#   2. The fluid splitter and the merger act every `every` = 5 steps (the original: every
#      step), chosen when a step in which particles split or merge rebuilt the neighbour list
#      (it now patches it, neighbours.update_placed). In 5 steps
#      (dt = 82 us at H/dx = 20) a particle at 5 m/s moves 2 mm = 0.14 dx, so a split lands
#      at most that far inside.
#      `every: 1` gives the original's schedule.
#   3. The step is fixed at dt = 0.25 hf/c with hf = h0/2 (the fine resolution's step) from
#      the start: the zone's walls are fine from the first step.
#   4. New fluid daughters are relaxed (beta > 0; beta = 0 is the original's split, as the
#      dissertation's run). The fixed pattern fits a lattice parent (the daughters' Shepard
#      sum cs = sum_j m_j/rho_j W_ij is 1.005) but not the jet's distorted coarse particles:
#      their daughters carry the parent's density, so the volume m/rho, yet sit 10-40 % too
#      close for it (cs = 1, the kernel's partition of unity, is a particle set that fills the
#      volume it carries), and the copied density does not see it (1 % of density is 4 rho g
#      H): unrelaxed, the zone's pressure at the impact comes out low and fluid enters the
#      zone's walls. The fluid splitter flags its daughters (`active: act`, the original's
#      key); for `life` = 20 steps a daughter with cs > 1 is shifted down the gradient of cs,
#      dr = -beta (2h)^2 grad cs (the particle-shifting law of delta+-SPH, Sun et al. 2017,
#      with its coefficient CFL Ma = 0.2 x 0.1 = 0.02), added to the position update. Only
#      over-packed daughters move, so a free surface (cs < 1) is not pushed out; `life`
#      bounds it to new daughters. Positions only:
#      mass, velocities and densities are untouched (mass and momentum kept; the split's
#      centre of mass and angular momentum move by m dr). Any refined scene can use the same
#      equations and key (tests/physics/test_split_relaxation.py checks them on a jittered
#      periodic lattice: the daughters' cs 90th percentile from 1.27 to 1.06).
# The pressure sensors (sensors.txt, as in dam_break.yaml) use the fine support 2 hf, the
# uniform H/dx = 40 run's, since the particles around them are the fine ones. particles.txt
# holds the live particle count and the total fluid mass at every frame (the splits and
# merges so far are the run's counters: state.counters["merged"], ["next_id"]).
#
# Checks (benchmarks/validation/dam_break_refined.py --unrelaxed, docs/validation/
# dam_break_refined.*; the conservation and placement checks in
# tests/physics/test_dam_break_refined.py): runs stably with a bounded particle count; the
# sensor-1 pressure rise, impact peak (filtered, before t* = 3) and plateau against the
# experiment and the uniform H/dx = 20 and 40 runs; the packing of the zone's refined fluid
# (cs at the frame of the impact, t* = 2.86). Measured to t* = 5.5: finite throughout, 69
# wall and 205 fluid splits, 288 merges (1 skipped: its radius solve did not converge), 1379
# -> 1913 live particles, fluid mass constant to 1.6e-16; sensor 1 rises at t* = 2.68
# (uniform H/dx 20: 2.66, 40: 2.58, experiment 2.44), its impact peak is 1.98 rho g H at t* =
# 2.77 (20: 2.27, 40: 2.34; unrelaxed, beta = 0: 1.30) and its plateau over t* in [3, 5] 0.69
# (20: 0.75, 40: 0.67, unrelaxed 0.67, experiment 0.72); the zone's refined fluid has cs
# median 0.99 and 90th percentile 1.07 at the impact (unrelaxed 1.15 and 1.42; the uniform
# H/dx 40 run's fluid there 0.99 and 1.02), and at most 2 fluid particles lie inside the walls
# at a frame (unrelaxed 9, uniform runs 1-2).
# Open: the peak is still about 15 % below the uniform runs', with the zone's packing now as
# the uniform H/dx = 40 run's. An earlier session's experiments (from a t* = 2.2 checkpoint)
# found that any resolution change at the corner lowers the peak, the zone's walls split with
# the fluid kept coarse too (1.50; both splitters off: 2.45), and that neither the splitting
# lag (every 1 or 5), the probe radius, the time step nor the daughters' rotation causes it.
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
        - beta: 0.02        # shifting of new fluid daughters (0: the original's split)
        - life: 20          # steps a new fluid daughter may be shifted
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
        - act: 0            # 1 on a new fluid daughter (the splitter's `active`), down to 0
          print: false
        - cs: 1             # a young daughter's Shepard sum
          print: false
        - dr: 0|0           # its shift in this step
          print: false
    equations:
      - smoothing: h = h0*sqrt(min(m/m0,1))
      - fluid_mass: mf = m*fl
      - shepard: cs = sph_S(1,m,rho,Wp52220,2*h)
        condition: gt(act,0.5/life)
      - relax: dr = -beta*(2*h)^2*sph_G(1,m,rho,Wp52220,2*h)*gt(act,0.5/life)*gt(cs,1)
        condition: fl
      - age: act = act - 1/life
        condition: gt(act,0.5/life)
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
      - position: r = euler(r,v,dt) + dr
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
    active: act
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
