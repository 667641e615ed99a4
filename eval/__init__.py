"""Evaluation: the study's metrics, tables and learning curves over any backend."""
