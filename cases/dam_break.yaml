# Two-dimensional dam break of Lobovsky et al. 2014 (the dissertation's section 3.3.3,
# ../shared/reference/validation.md section 2): a water column A x H = 0.6 m x 0.3 m at the
# upstream wall of a tank 1.61 m long, released at t = 0.
#
# Method (weakly compressible SPH, every term an SFL equation; docs/walls.md, docs/corrections.md):
#   * frozen wall particles (gid 1): three layers of a uniform grid behind each wall face, never
#     moved; their pressure is extrapolated from the fluid every step as Adami et al. 2012
#     (Shepard average of the fluid pressure plus the hydrostatic term rho g.(r_w - r_f)) and
#     their density follows from the equation of state;
#   * fluid (gid 0): continuity with delta-SPH density diffusion of rho + rho0 g y / c^2 (the
#     hydrostatic-corrected form of Fourtakas et al. 2019, so a tank at rest is not diffused),
#     linear equation of state p = c^2 (rho - rho0), the symmetric pressure gradient, Monaghan
#     artificial viscosity (alpha = 0.02) with fluid and wall neighbours (the walls' v = 0 makes
#     it a numerical no-slip friction, ~alpha h c; without the wall terms the sensor-1 plateau
#     at H/dx = 40 is 1.2 rho g H instead of the experiment's 0.7), gravity; semi-implicit Euler
#     with a fixed dt = 0.25 h/c (one lax.scan per frame, differentiable);
#   * Wendland C2 kernel, h = 1.5 dx (support 3 dx = the three wall layers), c = 20 sqrt(gH)
#     (ten times the Ritter front speed 2 sqrt(gH)).
# Outputs (every step): levels.txt = time, the water levels at H1-H4 (x = 0.300, 0.865,
# 1.114, 1.3625 m; the highest fluid particle within dx of the gauge plus dx/2), the surge
# front (rightmost fluid particle plus dx/2) and 0; sensors.txt = time, the pressure at the
# downstream wall face x = 1.61 m at the heights 3, 15, 30 and 80 mm of sensors 1-4 (probe():
# first-order moving least squares over fluid and wall particles within 2h).
#
# Checks (benchmarks/validation/dam_break.py, docs/validation/dam_break.*): sensor 1 first
# rises above 0.1 rho g H at t sqrt(g/H) = 2.44 (within 0.15) and its plateau, the levels at
# H1-H4 against the experiment, and with --set A=0.3 (a square column) the surge front against
# Martin & Moyce 1952. With --set A=1.61 the tank is full and at rest: the hydrostatic test
# (tests/physics/test_hydrostatic_tank.py).
simulation:
  case:
    workspace:
      constants:
        - Lt: 1.61          # tank length [m]
        - Ht: 0.6           # wall height [m]
        - H: 0.3            # column height [m]
        - A: 0.6            # column width [m]
        - nH: 40            # particles over the column height
        - dx: H/nH
        - h: 1.5*dx
        - csize: 2*h
        - g: 9.81
        - gvec: 0|-g
        - rho0: 1000
        - c: 20*sqrt(g*H)
        - mass: rho0*dx^2
        - alpha: 0.02       # artificial viscosity
        - delta: 0.1        # delta-SPH density diffusion
      variables:
        - dt: 0.25*h/c
        - T: 0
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
      fields:
        - fl: eq(gid,0)     # 1 for fluid, 0 for wall particles
          print: false
        - mf: mass*fl       # the fluid's mass: sums over fluid neighbours only
          print: false
        - a: 0|0
        - v: 0|0
        - rho: rho0 + fl*rho0*g*(H-elem(r,1,0))/c^2
        - rho_dot: 0
        - p: c^2*(rho-rho0)
    equations:
      - continuity: rho_dot = -rho*sph_D00(v,mass,rho,Wp52220,2*h) + delta*h*c*sph_L0(rho+rho0*g*elem(r,1,0)/c^2,mf,rho,Wp52220,2*h)
        condition: fl
      - density: rho = euler(rho,rho_dot,dt)
        condition: fl
      - state: p = c^2*(rho-rho0)
        condition: fl
      - wall_pressure: p = (sph_S(p,mf,rho,Wp52220,2*h) + rho0*transpose(gvec)*(r*sph_S(1,mf,rho0,Wp52220,2*h) - sph_S(r,mf,rho0,Wp52220,2*h)))/max(sph_S(1,mf,rho,Wp52220,2*h),1e-9)
        condition: not(fl)
      - wall_density: rho = rho0 + p/c^2
        condition: not(fl)
      - acceleration: a = -sph_G11(p,mass,rho,Wp52220,2*h)/rho + alpha*h*c*sph_A(v,mass,rho,Wp52220,2*h) + gvec
        condition: fl
      - velocity: v = euler(v,a,dt)
        condition: fl
      - position: r = euler(r,v,dt)
        condition: fl
      - clock: T = T + dt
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
    data: probe(p,Lt|0.003,2*h,Wp52220);probe(p,Lt|0.015,2*h,Wp52220)|probe(p,Lt|0.03,2*h,Wp52220);probe(p,Lt|0.08,2*h,Wp52220)
    condition: true
