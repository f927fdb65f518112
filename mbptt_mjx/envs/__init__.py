"""Environments: analytic and MJX bodies sharing one task code per experiment."""
