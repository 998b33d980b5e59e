"""Analysis of scenarios and plans: static optimum, bounds, optimality checks."""
