version: 1
crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 2.0, y: 0.0}
  C:
    x: 4.0
    y: 0.0
    reliability:
      left: {back: 0.2, left: 0.7, straight: 0.15, right: 0.05}
paths:
  a: {from: A.E, to: B.W}
  b: {from: B.E, to: C.W}
reliability:
  forward: {back: 0.05, left: 0.10, straight: 0.70, right: 0.10}
  back: {back: 0.70, left: 0.10, straight: 0.10, right: 0.10}
  left: {back: 0.10, left: 0.70, straight: 0.15, right: 0.05}
  right: {back: 0.10, left: 0.05, straight: 0.15, right: 0.70}
