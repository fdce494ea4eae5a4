"""The project's benchmarks; ``python -m bench`` runs them all and prints one table (bench/__main__.py)."""
