"""Closed-loop evaluation: conditions, trials, the reference controllers, success tables and pictures."""
