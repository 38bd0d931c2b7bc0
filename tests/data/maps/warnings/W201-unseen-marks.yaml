# Marks where the line follower does not stop on an untaped floor (W201): the dead end
# D, the bend E, and T's bar; the mark arriving at T up its stem is read (no warning).
version: 1
name: unseen-marks
crossroads:
  T: {x: 0.0, y: 0.0}
  D: {x: -2.0, y: 0.0, mark: 1}
  E: {x: 2.0, y: 0.0}
  F: {x: 2.0, y: -2.0}
  G: {x: 0.0, y: -2.0}
paths:
  a: {from: T.W, to: D.E}
  b:
    from: T.E
    to: E.W
    marks: {to: 2, from: 3}
  c: {from: E.S, to: F.N}
  d: {from: F.W, to: G.E}
  g:
    from: G.N
    to: T.S
    marks: {to: 1}
