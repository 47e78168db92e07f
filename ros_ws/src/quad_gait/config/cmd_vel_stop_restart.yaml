# Walk, stop, stand, walk again (15 s): the strides go to zero over a step and come back.
segments:
  - {t: 0.0, vx: 0.4}
  - {t: 5.0, vx: 0.0}
  - {t: 9.0, vx: 0.4}
