# yaml-language-server: $schema=map.schema.json
#
# A small warehouse: a store dock, two work stations, a packing bench and a charging
# spot on dead-end spurs off two aisles. T-junctions, one bend (B0), two 4-way
# crossings (A2, A3) and a turnaround loop at A3. Aisle and spur lengths differ
# (1.6 m to 4.3 m), which is what the localization's shape matching feeds on.
# Lengths and positions in metres; branches E (+x), N (+y), W, S.
#
#            W1
#            |m
#   B0--d---B1---e---B2---f---B3--p--CH
#   |g                |h       |k
#   |                 |        |
#   A0--a---A1---b---A2---c---A3--+
#   |s       |r       |n       | q|   (q: loop out east, back from the south)
#  ST(west)  PK       W2       +--+
version: 1
name: warehouse
description: Store, two work stations, packing and a charger on two aisles.

crossroads:
  ST: {x: -2.2, y: 0.0, description: store dock (dead end)}
  A0: {x: 0.0, y: 0.0}
  A1: {x: 3.0, y: 0.0}
  A2:
    x: 6.8
    y: 0.0
    description: worn tape at this crossing; left turns fail more often
    reliability:
      left: {back: 0.10, left: 0.60, straight: 0.25, right: 0.05}
  A3: {x: 10.9, y: 0.0}
  B0: {x: 0.0, y: 4.3}
  B1: {x: 3.6, y: 4.3}
  B2: {x: 6.8, y: 4.3}
  B3: {x: 10.9, y: 4.3}
  W1: {x: 3.6, y: 6.8, description: work station 1 (dead end)}
  W2: {x: 6.8, y: -2.9, description: work station 2 (dead end)}
  PK: {x: 3.0, y: -1.6, description: packing bench (dead end)}
  CH: {x: 12.8, y: 4.3, description: charging spot (dead end)}

paths:
  s: {from: ST.E, to: A0.W}
  a: {from: A0.E, to: A1.W}
  b: {from: A1.E, to: A2.W}
  c: {from: A2.E, to: A3.W}
  d: {from: B0.E, to: B1.W}
  e: {from: B1.E, to: B2.W}
  f: {from: B2.E, to: B3.W}
  g: {from: A0.N, to: B0.S}
  h: {from: A2.N, to: B2.S}
  k: {from: A3.N, to: B3.S}
  m: {from: B1.N, to: W1.S}
  n: {from: A2.S, to: W2.N}
  r: {from: A1.S, to: PK.N}
  p: {from: B3.E, to: CH.W}
  q:
    description: turnaround loop at A3, clockwise as q1
    from: A3.E
    to: A3.S
    geometry:
      points:
        - {x: 10.9, y: 0.0}
        - {x: 12.2, y: 0.0}
        - {x: 12.2, y: -1.8}
        - {x: 10.9, y: -1.8}
        - {x: 10.9, y: 0.0}

# Table 1 of the paper (measured on the paper's robot).
reliability:
  forward: {back: 0.05, left: 0.10, straight: 0.75, right: 0.10}
  back: {back: 0.70, left: 0.10, straight: 0.10, right: 0.10}
  left: {back: 0.10, left: 0.70, straight: 0.15, right: 0.05}
  right: {back: 0.10, left: 0.05, straight: 0.15, right: 0.70}

stations:
  store: ST
  workstation1: W1
  workstation2: W2
  packing: PK
  charger: CH
