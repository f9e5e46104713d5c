"""The lab's HTTP API, one router per concern (every action of the page is an endpoint).

- ``app.routes.trial``: the lab's state, genome, controls and the current trial;
- ``app.routes.maps``: maps and batches in the worker, and its job table;
- ``app.routes.library``: the genome library;
- ``app.routes.evolution``: evolution in the worker and its event stream;
- ``app.routes.tools``: the page's trial tools (new noise, to the end, the scene's mark,
  repeats) and the maps a genome opens with;
- ``app.routes.page``: the page and its scripts.
"""

from app.routes import evolution, library, maps, tools, trial

API_ROUTERS = (trial.router, tools.router, maps.router, library.router, evolution.router)

__all__ = ["API_ROUTERS"]
