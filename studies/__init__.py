"""Study definitions (installed as the ``windcli.studydefs`` resources). No physics here."""
