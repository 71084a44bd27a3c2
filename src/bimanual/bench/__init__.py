"""Benchmarks: bimanual's solver side by side with reference NLP solvers (`bimanual bench`)."""
