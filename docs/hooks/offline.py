"""mkdocs hook: a site that fetches nothing.

Material's offline plugin adds a script from a CDN (a polyfill that lets the search worker run
under file://). The site must open from a file:// path with no network, so that script is taken
out again, and docs/javascripts/file-worker.js (listed in mkdocs.yml's extra.polyfills) does its
job; the plugin's other work stays (no directory URLs, the search index inlined).
"""
from __future__ import annotations

from mkdocs.plugins import event_priority


@event_priority(-100)  # after the offline plugin's on_config
def on_config(config):
    polyfills = config.extra.get("polyfills", [])
    config.extra["polyfills"] = [url for url in polyfills if not url.startswith(("http://", "https://"))]
    return config
