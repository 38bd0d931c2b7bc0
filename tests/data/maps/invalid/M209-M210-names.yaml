version: 1
crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 2.0, y: 0.0}
paths:
  a: {from: A.E, to: B.W}
  a1: {from: A.N, to: B.N, geometry: {points: [{x: 0, y: 0}, {x: 0, y: 1}, {x: 2, y: 1}, {x: 2, y: 0}]}}
stations:
  B: A
  dock: Z
