"""The live viewer (``deltafield view``, docs/viewer.md).

* :mod:`.document` -- the scene as the page edits it, every change checked by
  the scene schema, saved as a TOML file that renders the same bytes;
* :mod:`.core` -- the renderers kept in step with it (full frame and preview),
  the panels, the screenshot; what ``scripts/bench_viewer.py`` drives;
* :mod:`.framing` -- the photo's camera as the browser's camera;
* :mod:`.server` -- the page, on viser (the optional ``viewer`` extra).
"""
