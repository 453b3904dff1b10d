"""Gradient-based gain tuning through the whole rollout (``jaxquad tune``)."""
