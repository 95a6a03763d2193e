# A disc on a flat floor with Mindlin's tangential spring: dem_l / dem_a with the ninth
# argument dt (Hertz-Mindlin: normal Hertz spring and Tsuji dashpot, tangential spring
# k_t = 8 G* sqrt(R* delta) on the displacement accumulated since the contact began, capped by
# Coulomb's mu |F_n|), 2-D, velocity Verlet with a predicted velocity and spin.
#
#   A disc (R = 0.01 m, m = 0.01 kg, I = m R^2/2; E = 10 MPa, nu = 0.3) rests on the floor at
#   its static overlap delta0 = (m g/k)^(2/3) = 2.62e-5 m (k the pair's Hertz stiffness) and
#   is given vx = v0 with no spin, or it falls onto the floor at an angle (parameters vy0 and
#   h0, the height of its lowest point). The floor is one frozen disc of radius Rf = 1000 m,
#   as in cases/dem_rolling.yaml. G = E/(2 (1 + nu)), G* = G/(2 (2 - nu)) (the floor's
#   material is the disc's), R* = R Rf/(R + Rf), a0 = sqrt(R* delta0):
#   * v0 = 1e-4 m/s, mu = 0.3, e = 1: the contact sticks (the spring force ~4e-4 N stays far
#     below mu m g = 0.029 N) and the contact point oscillates about its rest position at
#         omega_t = sqrt(k_t (1/m + rc^2/I)),  k_t = 8 G* a0,  rc = R - delta0/2
#     (1/m + rc^2/I = 3/m for a disc, the "1/2 inertia factor"; 7/(2m) for a sphere):
#     omega_t = 1178 rad/s; the centre's vx swings about the rolling speed
#     v_roll = v0/(1 + I/(m rc^2)) = 2/3 v0, vx = v_roll + (v0 - v_roll) cos(omega_t t).
#   * v0 = 0.1 m/s, mu = 0.3, e = 0.5 (cases/dem_rolling.yaml with the spring): it slides,
#     spins up until t = v0/(3 mu g) = 11 ms and rolls at v0/(1 + I/(m rc^2)) = 2/3 v0; from
#     then on the spring holds the contact point (its slip oscillates and dies out with the
#     tangential dashpot, instead of chattering about 0 as with Coulomb's law alone).
#   * falling at an angle onto the floor (g = 0, h0 > 0, vy0 < 0, vx = v0): the rebound as
#     in Maw, Barber & Fawcett's oblique impact of elastic spheres.
#
# Outputs: vx, the slip vx + w rc of the contact point and vy, every step (mindlin.txt once per
# output time).
#
# Checks (tests/physics/test_dem_mindlin.py, float64, dt = 1e-5 s):
# * stick (v0 = 1e-4, e = 1): the period from the zero crossings of vx - v_roll within 1e-4
#   of 2 pi/omega_t (measured -2.3e-5; sqrt(k_t/m) alone would give 680 rad/s), vx within
#   1e-3 of the swing from the cosine over 3.7 periods (measured 5.5e-4), no decay;
# * rolling (v0 = 0.1, e = 0.5): vx falls at mu g while sliding (measured 2e-6 relative) and
#   ends at 2/3 v0 (measured 1.1e-4 relative);
# * oblique impacts (g = 0, h0 = 1e-6: the disc starts just above the floor, vy0 = -1 m/s,
#   e = 1): gross sliding (vx0 = 1, mu = 0.1) vx' = vx0 - mu (1 + e) vn = 0.8 (measured
#   error 2.5e-6) and the contact point's velocity as an ODE solution (3e-6); no slip
#   (mu = 1000, vx0 = 0.1 and 0.3): tangential restitution 0.58176 against 0.58137 from an
#   ODE solution of the Hertz-Mindlin equations (3.8e-4; 6e-5 at dt = 2.5e-6); between
#   (vx0 = 0.5, mu = 0.1) the contact point leaves backwards (-0.087 m/s).
simulation:
  case:
    workspace:
      constants:
        - R: 0.01
        - Rf: 1000
        - m: 0.01
        - E: 1e7
        - nu: 0.3
        - mu: 0.3
        - e: 1
        - g: 9.81
        - v0: 1e-4
        - vy0: 0
        - h0: 0
        - k: 4/3*E/(2*(1 - nu^2))*sqrt(R*Rf/(R + Rf))    # the pair's Hertz stiffness
        - delta0: (m*g/k)^(2/3)
        - rc: R - delta0/2
      variables:
        - dt: 1e-5
        - T: 0
        - vx: v0
        - vy: vy0
        - slip: v0
      particle_system:
        domain:
          cell_size: 2*Rf|2*Rf
          minimum: -1|-1
          maximum: 1|1
          boundary: cutoff|cutoff
        # the disc (id 0) at (0, R - delta0 + h0), the floor disc (id 1) at (0, -Rf)
        grid:
          gid: 0
          gpos: -R/2|R - delta0 + h0 - R/2
          gsize: R|R
          gip_dist: R|R
        grid:
          gid: 1
          gpos: -R/2|-Rf - R/2
          gsize: R|R
          gip_dist: R|R
      fields:
        - Ri: if(eq(id, 0), R, Rf)
        - mi: if(eq(id, 0), m, 1e6*m)
        - v: eq(id, 0)*(v0|vy0)
        - w: 0
          symmetric: false
        - vp: v
        - wp: w
        - a: eq(id, 0)*(0|-g)*gt(h0, 0)
        - al: 0
    equations:
      - move: r = verlet_r(r, v, a, dt)
        condition: eq(id, 0)
      - predict: vp = v + a*dt
        condition: eq(id, 0)
      - predict_spin: wp = w + al*dt
        condition: eq(id, 0)
      - force: a = dem_l(vp, wp, Ri, mi, E, nu, mu, e, dt)/m - g*(0|1)
        condition: eq(id, 0)
      - torque: al = dem_a(vp, wp, Ri, mi, E, nu, mu, e, dt)/(m*R^2/2)
        condition: eq(id, 0)
      - kick: v = verlet_v(v, a, dt)
        condition: eq(id, 0)
      - spin: w = verlet_v(w, al, dt)
        condition: eq(id, 0)
      - velocity: vx = fsum(eq(id, 0)*elem(v, 0, 0))
      - rising: vy = fsum(eq(id, 0)*elem(v, 1, 0))
      - slipping: slip = vx + fsum(eq(id, 0)*w)*rc          # w < 0: clockwise
      - clock: T = T + dt
  parameter_space:
    simulated_time: 0.01
    print_interval: 0.001
  output:
    file: mindlin.txt
    data: vx|slip|vy
    condition: write_case
