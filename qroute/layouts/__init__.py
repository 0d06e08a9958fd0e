"""Reading layout files (YAML graphs and grids, MovingAI maps and scenario files) into a ``Layout``.

Every module here depends only on ``qroute.files`` and ``qroute.errors``; nothing here knows about
rewards, models or training."""
