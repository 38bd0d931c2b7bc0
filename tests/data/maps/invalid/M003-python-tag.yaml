version: 1
crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 2.0, y: 0.0}
paths:
  a: !!python/object/apply:os.system ["echo pwned"]
