"""Baselines the papers compare against: paper 002's interaction ProMP."""
