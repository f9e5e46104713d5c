"""The shipped genome files, installed as the data package ``app.genomes``.

This file only makes the folder a package, so that ``importlib.resources`` finds it in an
editable install as in a wheel (``app/resources.py``).
"""
