version: 1
crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 2.0, y: 0.0}
paths:
  a:
    from: A.E
    to: B.W
    geometry:
      recordings: {a1: no-such-recording.csv}
