# A straight run with speed steps (simulate --cmd-vel; 20 s): each segment holds from its t (s)
# until the next; vx in m/s, wz in rad/s.
segments:
  - {t: 0.0, vx: 0.3}
  - {t: 5.0, vx: 0.45}
  - {t: 10.0, vx: 0.6}
  - {t: 15.0, vx: 0.8}
