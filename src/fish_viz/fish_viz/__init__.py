"""Watching a run live: markers for RViz and Foxglove (live_view), a Foxglove WebSocket relay (foxglove_relay)."""
