"""Distributed containment control laws (pure numpy; never imports mujoco)."""
