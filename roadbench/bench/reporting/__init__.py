"""Reporting results: the leaderboard (statistics, ranks, per-axis breakdowns), its
terminal, Markdown, CSV and HTML forms, the figures and the published form of a hidden
run. It reads the rows :mod:`roadbench.bench.running` wrote and never runs an estimate."""
