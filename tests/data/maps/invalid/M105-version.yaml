version: 2
crossroads:
  A: {x: 0.0, y: 0.0}
paths: {}
