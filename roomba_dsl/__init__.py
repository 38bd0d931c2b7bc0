"""roomba-dsl: maps, missions, localization and execution for line-following Roombas.

The pipeline (see docs/): a YAML map loads into one frozen
:class:`~roomba_dsl.map.model.Map`; a mission script compiles against it into a Plan;
the executor runs the Plan on a Robot (simulated, virtual over a pty, or real) and
checks a Bayes belief at every crossroad.
"""

__version__ = "0.1.0"
