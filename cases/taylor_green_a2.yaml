# Taylor-Green vortex: the dissertation's appendix A.2 configuration, exactly as printed.
#
# Periodic unit box, L/dx = 100, WCSPH with continuity (sph_D00), a background-pressure EOS,
# the symmetric pressure gradient (sph_G11), a Morris viscous term (nu = 0.005, Re = 200),
# particle shifting (sph_G + sph_T anti-clumping term) and a CFL time step. It loads and runs
# unmodified (tests/engine/test_interactions.py).
#
# What it does: under today's operator semantics this printed form is unstable. Its kernel
# support is 2h = csize ~ 2.17 dx (Wendland h = 1.09 dx), too small: the lattice moment of the
# kernel is 2.3 % off (tests/operators/test_sph.py) and particles clump. At L/dx = 50 we measure
# E/E0 = 0.908 at t = 0.1 and 0.465 at t = 0.5 (exact 0.924 and 0.674). In the original C++ tool
# it collapses faster (E/E0 = 0.43 at t = 0.1): there sph_T ignores its reference distance
# (hard-coded 1.0, far outside the kernel), which switches the anti-clumping term off; with that
# bug emulated our run keeps only E/E0 = 0.015 at t = 0.5, and without any shifting 0.004.
# The validated form is cases/taylor_green.yaml.
simulation:
  case:
    workspace:
      constants:
        - L: 1
        - dx: L/100
        - csize: L/2/floor(L/2/(dx*2.1))
        - rho0: 1000
        - c: 20
        - h: csize/2
        - mass: dx^2*rho0
      variables:
        - dt: 0.0001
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
      - acc1: a=a+0.005*sph_L0(v,mass,rho,Wp52220,2*h)
      - dC0: dC=sph_G(1,mass,2*rho,Wp32220,2*h)
      - dC1: dC=dC+sph_T(h,-0.5,mass/rho,1,Wp32220,2*h)
      - delta_r: delta_r=-0.1/c*2*h^2*dC
      - vel0: v=euler(v,a,dt)
      - pos0: r=euler(r,v,dt)+delta_r
      - new_dt: dt=0.2*min(sqrt(fmin(h/(magnitude(a)+0.001))),fmin(h/c))
  parameter_space:
    simulated_time: 2
    print_interval: 0.05
