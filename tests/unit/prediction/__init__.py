"""Unit tests of the prediction core (services.prediction)."""
