"""Who may reach the API and the designer, and what they may open: one policy for both servers.

``hosts``: loopback, the names each server answers to (the ``Host`` rule) and the pages that
may use it (the ``Origin`` rule). ``ports``: which serial ports a browser or an API client may
open. ``framing``: the headers that keep every page out of another site's frames. Free of
FastAPI and viser, so both servers (and ``app.access.settings``) use it; see docs/network.md.
"""
