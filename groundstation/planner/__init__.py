"""Centralized allocation and scheduling (pure numpy/scipy)."""
