"""Learning in the lab: Q-learning, HAQL, HfDAQL, heuristics, the teacher, experiments."""
