# yaml-language-server: $schema=map.schema.json
#
# The paper's map (maps/paper.yaml) with tape marks: short stripes of tape across the
# line just before a crossroad, which the robot counts with its front line sensors.
# A crossroad's `mark` is laid on every line into it; a path's `marks` on that path
# only (`to`: before its `to` end; `from`: before its `from` end).
version: 1
name: marked
description: The paper's map with tape marks (docs/maps.md, "Tape marks").

crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 2.5, y: 0.0, mark: 1}  # 1 stripe before B on every line into it
  C: {x: 2.5, y: -2.0}

paths:
  a:
    from: A.E
    to: B.W
    marks: {from: 2}  # 2 stripes before A, seen arriving on a2 (B's mark covers a1)
  b:
    from: C.N
    to: B.S
  c:
    # derived: south out of A, one corner, east into C
    from: A.S
    to: C.W
    marks: {to: 3}  # 3 stripes before C on c1
  d:
    description: loop at A; d1 runs clockwise (out west, back from the north)
    from: A.W
    to: A.N
    geometry:
      points:
        - {x: 0.0, y: 0.0}
        - {x: -1.0, y: 0.0}
        - {x: -1.0, y: 1.0}
        - {x: 0.0, y: 1.0}
        - {x: 0.0, y: 0.0}
  e:
    description: loop at B; e1 runs clockwise (out north, back from the east)
    from: B.N
    to: B.E
    geometry:
      points:
        - {x: 2.5, y: 0.0}
        - {x: 2.5, y: 1.2}
        - {x: 3.7, y: 1.2}
        - {x: 3.7, y: 0.0}
        - {x: 2.5, y: 0.0}
  f:
    description: loop at C; f1 runs clockwise (out east, back from the south)
    from: C.E
    to: C.S
    geometry:
      points:
        - {x: 2.5, y: -2.0}
        - {x: 3.3, y: -2.0}
        - {x: 3.3, y: -3.4}
        - {x: 2.5, y: -3.4}
        - {x: 2.5, y: -2.0}

# The paper's Table 1: p(real turn | commanded action); each action's column sums to 1.
reliability:
  forward: {back: 0.05, left: 0.10, straight: 0.75, right: 0.10}
  back: {back: 0.70, left: 0.10, straight: 0.10, right: 0.10}
  left: {back: 0.10, left: 0.70, straight: 0.15, right: 0.05}
  right: {back: 0.10, left: 0.05, straight: 0.15, right: 0.70}

stations:
  store: A
  workstation: C
