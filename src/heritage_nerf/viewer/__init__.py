"""The web viewer: the built front end (``static/``, from ``web/``) and the server of ``hnerf view``.

``serve(asset_dir, host, port)`` returns a :class:`ViewerServer`; ``.start()`` serves it from a
thread, ``.url`` is the page to open, ``.shutdown()`` stops it. See docs/viewer.md.
"""

from heritage_nerf.viewer.server import STATIC, ViewerError, ViewerServer, check_asset_dir, serve

__all__ = ["STATIC", "ViewerError", "ViewerServer", "check_asset_dir", "serve"]
