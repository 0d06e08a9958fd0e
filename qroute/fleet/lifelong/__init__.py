"""Lifelong fleets (issue 20): robots that keep receiving tasks, planned one PIBT step at a time.

``files`` reads the League of Robot Runners problem files (and qroute's own robots/tasks files),
``assign`` hands tasks out by a stated rule, ``simulate`` runs the steps, ``check`` re-scores a plan.
No terminal I/O here: the command is qroute.cli.lifelong.
"""
