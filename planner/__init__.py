"""Recovery planner: descent trajectory, atmosphere, cvxpy plan search, re-verification, reports."""
