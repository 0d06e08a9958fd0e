"""Training: the options and the plan, Q-learning, SARSA and value iteration, goal shards on a
Dask cluster, and the one train -> check -> record -> save pipeline both use."""
