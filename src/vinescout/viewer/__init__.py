"""The mission viewer: one self-contained web page per run, to look at rather than read.

``build_page(folder)`` writes ``folder/index.html`` for a ``vinescout mission`` output
folder or a ``vinescout fly`` folder: the field, barrels, each drone's planned and
flown path, replans and collisions, hotspots true / found / false with their detections,
the tractor route in order, a time slider that replays the flight with the selected
drone's local map, and the report's numbers. Leaflet and the run's data are inlined, so
the page works opened from disk with no network. ``serve`` shows it on 127.0.0.1.

Modules: ``load`` reads and checks a folder (``ViewerInputError`` names the file and
what is wrong), ``downsample`` thins what would make the page slow, ``page`` builds the
data block and the HTML, ``serve`` is the small local HTTP server.
"""

from vinescout.viewer.load import FolderData, ViewerInputError, folder_kind, load_folder
from vinescout.viewer.page import PAGE_NAME, Page, build_data, build_page, render_html
from vinescout.viewer.serve import PageServer, serve_page

__all__ = ["FolderData", "Page", "PageServer", "PAGE_NAME", "ViewerInputError", "build_data", "build_page",
           "folder_kind", "load_folder", "render_html", "serve_page"]
