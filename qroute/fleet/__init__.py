"""Fleets: collision-free timed routes for many robots at once (multi-agent path finding).

- ``instance``: the robots (name, start, goal) read from a pairs file or a MovingAI ``.scen``,
  validated, with their exact lower bounds;
- ``guidance``: each goal's ranking of locations, read from the model's learned values;
- ``pibt``: one PIBT step (callable step by step with changing goals);
- ``lacam``: LaCAM*, the anytime complete search over configurations that PIBT feeds;
- ``refine``: large neighbourhood search that improves a plan's sum of costs;
- ``planner``: guidance, bounds, LaCAM* then the refinement, within the time limit;
- ``rules``: the rules of a plan and the checker that names every violation;
- ``planio``: writing and reading plans (text, json, csv, the LaCAM/PIBT result file);
- ``picture``: ``--image`` (the plot extra);
- ``command``: the bodies of ``qroute fleet`` and ``qroute check-fleet``.

Nothing here but ``command`` writes to a terminal.
"""
