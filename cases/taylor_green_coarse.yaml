# Taylor-Green vortex decay, validated, coarse variant: L/dx = 50 (otherwise cases/taylor_green.yaml).
#
# The appendix A.2 configuration (cases/taylor_green_a2.yaml) with these changes only:
#   1. kernel support 2h = csize = L/2/floor(L/2/(3.1 dx)) = 3.125 dx instead of 2.17 dx
#      (the printed support is too small for the Wendland C2 kernel: particles clump);
#   2. the viscosity 0.005 is the constant nu (same value), so it can be fitted or swept;
#   3. a clock T, the constant E0 = rho0 L^2/4 and an output series energy.txt of E/E0 at
#      every frame (figure 3.8's curve).
# The operators themselves differ from the original tool in one place that matters here:
# sph_T honours its reference distance (its first argument, h), so the anti-clumping term of
# the particle shifting is active (the original hard-codes 1.0 and loses it).
#
# Checks (tests/physics/test_taylor_green.py, benchmarks/tgv_accuracy.py): E/E0 against
# exp(-16 pi^2 nu t) (0.6738 at t = 0.5, 0.4540 at t = 1); measured at L/dx = 100:
# |E/E0 - exact| = 0.0028 at t = 0.5 and 0.0006 at t = 1 (L1 velocity error 0.8 %); at
# L/dx = 50 (this file): 0.017 and 0.014 (L1 2.1 %). The last digit moves with round-off (an
# earlier build gave 0.0004 at t = 1 for L/dx = 100): the particle arrangement amplifies
# round-off to ~1e-4 in E/E0 by t = 0.5 (benchmarks/tgv_sensitivity.py).
simulation:
  case:
    workspace:
      constants:
        - L: 1
        - dx: L/50
        - csize: L/2/floor(L/2/(dx*3.1))
        - rho0: 1000
        - c: 20
        - h: csize/2
        - mass: dx^2*rho0
        - nu: 0.005
        - E0: rho0*L^2/4
      variables:
        - dt: 0.0001
        - T: 0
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
    equations:
      - cont: rho_dot=-rho*sph_D00(v,mass,rho,Wp52220,2*h)
      - irho0: rho=euler(rho,rho_dot,dt)
      - EOS0: p=c^2*(rho-rho0)+1000
      - acc0: a=-1/rho*sph_G11(p,mass,rho,Wp52220,2*h)
      - acc1: a=a+nu*sph_L0(v,mass,rho,Wp52220,2*h)
      - dC0: dC=sph_G(1,mass,2*rho,Wp32220,2*h)
      - dC1: dC=dC+sph_T(h,-0.5,mass/rho,1,Wp32220,2*h)
      - delta_r: delta_r=-0.1/c*2*h^2*dC
      - vel0: v=euler(v,a,dt)
      - pos0: r=euler(r,v,dt)+delta_r
      - clock: T=T+dt
      - new_dt: dt=0.2*min(sqrt(fmin(h/(magnitude(a)+0.001))),fmin(h/c))
  parameter_space:
    simulated_time: 2
    print_interval: 0.05
  output:
    data: fsum(mass*transpose(v)*v)/2/E0
    time: T
    file: energy.txt
    condition: write_case
