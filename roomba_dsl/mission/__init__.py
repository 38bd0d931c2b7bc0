"""Missions: the mission language and its compiler.

    text ──parse──▶ Mission AST ──check──▶ tasks ──plan──▶ Plan (steps + events)

- :mod:`~roomba_dsl.mission.parse` (the only lark user): text ▶ frozen AST with spans;
- :mod:`~roomba_dsl.mission.ast`: the AST node classes;
- :mod:`~roomba_dsl.mission.check`: names resolved against the map, ``repeat`` unrolled;
- :mod:`~roomba_dsl.mission.route` (over :mod:`~roomba_dsl.mission.search`): route search on the
  directed-path graph, ``plan_route`` for replanning a goal;
- :mod:`~roomba_dsl.mission.plan`: tasks ▶ Plan, ``continue_plan`` for replanning the rest;
- :mod:`~roomba_dsl.mission.model`: Plan, Step, Goal, tasks, events, costs;
- :mod:`~roomba_dsl.mission.compile`: ``compile_mission(text, map, file=...)``;
- :mod:`~roomba_dsl.mission.load`: ``compile_mission_file(file, map_override)``, a mission
  file and its map read and compiled (``--map`` wins, with warning W401).

The language reference is docs/missions.md.
"""
