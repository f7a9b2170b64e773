"""Acceleration estimation for the feedforward."""
