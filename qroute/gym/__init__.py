"""qroute's worlds in Gymnasium: every layout and goal an environment, judged with qroute's exact tools.

``pip install 'qroute[gym]'``. Importing this package imports Gymnasium and registers
``qroute/Route-v0``; nothing else in qroute imports Gymnasium.

- ``QrouteEnv`` (``gymnasium.make("qroute/Route-v0", layout=..., goal=...)``): see its docstring.
- ``policy(model, goal)``: a trained model's greedy policy as a callable, observation -> action.
- ``evaluate(env, policy)``: a policy's exact values, the share of states where it acts optimally,
  and (deterministic layouts) whether each route is shortest, from qroute's exact tools.

Gymnasium 1.x has no plugin entry points (0.26-0.29 read the ``gymnasium.envs`` group; 1.0 dropped
it), so the id is registered when this package is imported: ``import qroute.gym`` first, or name the
module in the id, ``gymnasium.make("qroute.gym:qroute/Route-v0", ...)``, which imports it.
"""

from __future__ import annotations

try:
    import gymnasium
except ModuleNotFoundError as exc:  # pragma: no cover - the extra is installed in the tests
    raise ModuleNotFoundError("qroute.gym needs Gymnasium, the 'gym' extra: pip install 'qroute[gym]'") from exc

from qroute.gym.env import QrouteEnv
from qroute.gym.judge import Evaluation, GreedyPolicy, evaluate, policy

ENV_ID = "qroute/Route-v0"

if ENV_ID not in gymnasium.envs.registry:
    gymnasium.register(id=ENV_ID, entry_point="qroute.gym.env:QrouteEnv")

__all__ = ["ENV_ID", "Evaluation", "GreedyPolicy", "QrouteEnv", "evaluate", "policy"]
