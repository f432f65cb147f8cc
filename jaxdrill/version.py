"""The package's version, in a leaf module that imports nothing of jaxdrill (so that any
module, at any layer, can write it into its files)."""

__version__ = "0.1.0"
