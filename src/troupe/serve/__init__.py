"""``troupe serve``: a local web app where a user drops a song and gets a group dance.

:mod:`troupe.serve.app` holds the FastAPI application, :mod:`troupe.serve.jobs` the bounded
job queue, :mod:`troupe.serve.pipeline` what one job does, ``page.html`` the page.

May import: every stage but :mod:`troupe.cli`.
"""
