version: 1
crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 2.0, y: 1.0}
paths:
  a: {from: A.E, to: B.W}
  d: {from: A.W, to: A.N}
  e:
    from: A.S
    to: B.S
    geometry:
      directed:
        x1: [{x: 0, y: 0}, {x: 0, y: -1}, {x: 2, y: -1}, {x: 2, y: 1}]
