"""The stand model files, shipped as package data (see models/README.md)."""
