"""Built-in DEM backends (the `engines/` folder), registered through entry points."""
