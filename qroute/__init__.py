"""qroute: a route planner for warehouse robots that learns its routes with tabular Q-learning."""

__version__ = "0.2.0"
