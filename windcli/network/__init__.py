"""Park data model, file loading and validation, Y-bus, AC power flow."""

from windcli.network.park import Park, load_park, paper_park_path

__all__ = ["Park", "load_park", "paper_park_path"]
