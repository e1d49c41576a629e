"""Prediction stack: CTRV, UKF, tracker, road map, policies, CHAMP and forecasts (pure numpy)."""
