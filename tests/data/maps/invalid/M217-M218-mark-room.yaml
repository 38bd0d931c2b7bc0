# Marks that do not fit: 4 stripes need 0.37 m before the crossroad and 0.4 m clear
# before them, more than the 0.3 m path a (M218); on the 0.74 m path b, 3 stripes at one
# end and 2 at the other need 0.32 + 0.27 m and 0.2 m between them (M217).
version: 1
crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 0.3, y: 0.0}
  C: {x: 0.3, y: 0.74}
paths:
  a: {from: A.E, to: B.W, marks: {to: 4}}
  b: {from: B.N, to: C.S, marks: {to: 3, from: 2}}
  c: {from: A.N, to: C.W}
