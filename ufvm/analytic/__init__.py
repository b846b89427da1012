"""Analytic flows (eqs 16-18, 24-25), settling theory (eqs 19-23), reaction force (eqs 40-47)."""
