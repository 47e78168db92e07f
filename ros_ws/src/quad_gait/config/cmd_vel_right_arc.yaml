# A right arc (10 s): 0.3 m/s turning at -0.1 rad/s, radius 3 m.
segments:
  - {t: 0.0, vx: 0.3, wz: -0.1}
