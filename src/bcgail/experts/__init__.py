"""Experts and rolling them out into demonstrations."""
