"""Plots at the edges: matplotlib figures built from plain data (no pyplot state, Agg-safe)."""
