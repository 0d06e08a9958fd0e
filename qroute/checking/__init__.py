"""How a trained model is judged: against the exact optimum of every trained pair, against the
optimal lengths of MovingAI scenario files, and by Monte Carlo trips under slip."""
