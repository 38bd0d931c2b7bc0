# The dock D at the end of a 2.0 m spur, a second 2.0 m spur to F; the loop around
# them is the same turned half round: arriving at D looks like arriving at F.
version: 1

crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 4.0, y: 0.0}
  C: {x: 4.0, y: 3.0}
  E: {x: 0.0, y: 3.0}
  D: {x: 6.0, y: 0.0}
  F: {x: -2.0, y: 3.0}

paths:
  a: {from: A.E, to: B.W}
  b: {from: B.N, to: C.S}
  c: {from: C.W, to: E.E}
  e: {from: E.S, to: A.N}
  d: {from: B.E, to: D.W}
  f: {from: E.W, to: F.E}

stations:
  dock: D
