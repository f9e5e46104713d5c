"""The lab's browser side (HTML, JS, CSS), installed as the data package ``app.static``.

This file only makes the folder a package, so that ``importlib.resources`` finds it in an
editable install as in a wheel (``app/resources.py``).
"""
