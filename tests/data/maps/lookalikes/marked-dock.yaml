# As two-spurs.yaml with two stripes before D.
version: 1

crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 4.0, y: 0.0}
  C: {x: 4.0, y: 3.0}
  E: {x: 0.0, y: 3.0}
  D: {x: 6.0, y: 0.0, mark: 2}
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
