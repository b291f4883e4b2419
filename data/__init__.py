"""Park and turbine files shipped with windcli (installed as the ``windcli.data`` resources)."""
