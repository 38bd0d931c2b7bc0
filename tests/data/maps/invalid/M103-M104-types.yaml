version: 1
crossroads:
  A: {x: zero, y: 0.0}
  B: {x: 2.0, y: 0.0}
paths:
  a: {from: A.Q, to: B.W}
reliability:
  forward: {back: -0.05, left: 0.15, straight: 0.80, right: 0.10}
  back: {back: 0.70, left: 0.10, straight: 0.10, right: 0.10}
  left: {back: 0.10, left: 0.70, straight: 0.15, right: 0.05}
  right: {back: 0.10, left: 0.05, straight: 0.15, right: 0.70}
