"""The package version, in a module of its own so that any floor can name it without importing the
package root (which imports the Predictor lazily)."""

__version__ = "0.6.0"
