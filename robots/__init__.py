"""Bundled robot descriptions (installed as the package data ``pvfc._robots``).

A regular package (not a namespace package) so that ``importlib.resources.files`` returns a
real directory; find the folder with ``pvfc._resources.data_dir("robots")``.
"""
