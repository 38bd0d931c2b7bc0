# A path-end mark on an end that is not `from` or `to` (M102), and a count of 0 (M104).
version: 1
crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 3.0, y: 0.0}
paths:
  a: {from: A.E, to: B.W, marks: {too: 2}}
  b:
    from: A.N
    to: B.N
    marks: {from: 0}
    geometry:
      points: [{x: 0.0, y: 0.0}, {x: 0.0, y: 1.0}, {x: 3.0, y: 1.0}, {x: 3.0, y: 0.0}]
