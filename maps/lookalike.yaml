# yaml-language-server: $schema=map.schema.json
#
# Two places the robot cannot tell apart (issue 13): the dock D at the end of a 2.0 m
# straight spur off B, and elsewhere a second 2.0 m straight spur, off E to F. The
# aisles around them are alike too (4.0 m and 3.0 m, turned half round), so from
# wherever the robot is put down, arriving at D looks exactly like arriving at F.
# `roomba-dsl validate` warns (W501); maps/lookalike-marked.yaml has the mark it proposes.
#
#   F--f--E----c----C
#         |         |
#         e         b
#         |         |
#         A----a----B--d--D (dock)
version: 1
name: lookalike
description: A dock at the end of a 2.0 m spur, and a second 2.0 m spur elsewhere.

crossroads:
  A: {x: 0.0, y: 0.0}
  B: {x: 4.0, y: 0.0}
  C: {x: 4.0, y: 3.0}
  E: {x: 0.0, y: 3.0}
  D: {x: 6.0, y: 0.0}
  F: {x: -2.0, y: 3.0}

paths:
  a: {from: A.E, to: B.W}
  b: {from: B.N, to: C.S}
  c: {from: C.W, to: E.E}
  e: {from: E.S, to: A.N}
  d: {from: B.E, to: D.W}
  f: {from: E.W, to: F.E}

stations:
  dock: D
