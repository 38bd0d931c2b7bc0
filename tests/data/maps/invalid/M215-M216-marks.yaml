# Marks the robot cannot read, or reads twice: more stripes than the controller counts
# (M215), and a path-end mark on an arrival the crossroad's own mark already covers
# (M216).
version: 1
crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 3.0, y: 0.0, mark: 5}
  C: {x: 3.0, y: 3.0, mark: 2}
paths:
  a: {from: A.E, to: B.W}
  b: {from: B.N, to: C.S, marks: {to: 1, from: 2}}
  c: {from: A.N, to: C.W}
