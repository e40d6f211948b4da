"""From maps to plans: circular interval sets, the minimum-regrasp search, plans, and the end-to-end pipeline."""
