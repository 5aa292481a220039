"""``swatch app``: a local web app to drop a photo and exemplars, paint regions, run a transfer,
relight the result and export it.

:mod:`swatch.app.server` is the HTTP server (the standard library's ``http.server``: it started
faster and weighs nothing beside bottle, Flask or Starlette, docs/app.md), bound to 127.0.0.1;
every browser tab gets a workspace folder of its own under the work folder. Transfers and exports
run in worker processes (:mod:`swatch.app.worker`) that report progress through a file and can
be cancelled. The page (``static/``) is plain HTML and JavaScript, served locally, and shows
results in the ``swatch view`` viewer.
"""
