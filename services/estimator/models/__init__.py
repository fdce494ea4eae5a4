"""Vehicle model files of services/estimator/thrust_model.py (TOML, package data)."""
