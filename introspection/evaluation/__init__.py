"""Offline evaluation: the paper's protocol and its metrics."""
